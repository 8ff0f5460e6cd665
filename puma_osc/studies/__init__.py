"""Studies: each module or package here is one study, imported by nothing (robustness,
rates, switch, obstacles, two hosts).

May import: puma_osc.experiment and every floor below it; never another study.
"""
