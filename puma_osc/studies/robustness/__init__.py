"""The robustness study: the bounds of eqs. (24)-(26) per scenario (``bounds`` CLI), the
runs, their metrics, the report and its figures.

May import: its own modules and the floors below puma_osc.studies.
"""
