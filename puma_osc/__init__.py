"""puma_osc: robust goal-positioned control in operational space on a PUMA 560.

Floors, lowest first; a folder imports only the standard library, its third-party packages
and the floors below it (test/test_layering.py):

    core/        what a running node needs, pure
    control/     the laws and their design rules, pure (sim_bridge/core beside it)
    ros/         ROS plumbing: codecs, QoS, bags, node helpers, the topic guard, paths
    nodes/       the executables, thin (sim_bridge/sim_node.py beside them)
    analysis/    after a run: metrics, fidelity targets, plots, ``analyze``
    experiment/  the harness: bringup, the model CLI, processes, what studies share
    studies/     robustness, rates, switch, obstacles, two hosts: imported by nothing
    bench/       benchmarks that print their figures
"""
