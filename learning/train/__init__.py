"""Negative-sampling training of the CE model (paper eq. 5), datasets and synthetic data."""
