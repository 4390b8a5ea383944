"""Stiction from routine loop data: read OP/PV/SP logs, identify f_s, report (docs/stiction-id.md)."""
