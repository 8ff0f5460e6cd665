"""Benchmarks: commands that print medians, percentiles and ratios beside their targets
(never timed tests).

May import: every floor but the studies.
"""
