"""Stiction models and compensation methods of the NMPC."""
