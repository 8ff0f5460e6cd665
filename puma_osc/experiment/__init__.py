"""The harness: ``bringup`` (a whole experiment), the ``model`` CLI, ``process.Process`` (one
node in its own process: bringup's, the benchmarks' and the tests'), and what the studies share
(running bringup on a scenario, analysing its bags).

May import: puma_osc.analysis, puma_osc.nodes, sim_bridge, puma_osc.ros, puma_osc.control,
puma_osc.core.
"""
