"""The two-host study: hosts as network namespaces (netplan, netns), cut links, captures
(capture, packets), link metrics, and the runs.

May import: its own modules and the floors below puma_osc.studies.
"""
