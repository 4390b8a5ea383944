"""Closed loop: runner, scenarios, metrics, and the model used as a plant."""
