"""Fitting rod parameters to observed motion (work in progress)."""
