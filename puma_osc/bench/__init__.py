"""Benchmarks: commands that print medians, percentiles and ratios (never timed tests)."""
