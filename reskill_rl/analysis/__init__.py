"""Evaluation, reports, plots and benchmarks. Nothing in the package imports this room back."""
