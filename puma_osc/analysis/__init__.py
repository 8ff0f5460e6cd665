"""After a run: metrics of a servo series, the fidelity targets, plots, ``analyze`` (bags).

May import: puma_osc.ros, puma_osc.control, puma_osc.core (and matplotlib).
"""
