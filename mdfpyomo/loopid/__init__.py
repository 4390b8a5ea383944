"""Stiction from routine loop data: read OP/PV/SP logs, identify f_s, report.

The method and its measurements: docs/stiction-id.md.
"""
