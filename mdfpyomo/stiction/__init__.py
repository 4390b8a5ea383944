"""Stiction terms of the paper's section III: smoothing (3), windup (18)-(21), deadband penalty (22)-(24)."""
