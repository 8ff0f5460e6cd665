"""The obstacle study: the demo's four experiments, the stall map, their metrics and figures.

May import: its own modules and the floors below puma_osc.studies.
"""
