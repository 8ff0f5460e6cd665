"""The executables' nodes, thin (message -> arrays -> rule -> message): parameter, servo,
goal, record (the sim is ``sim_bridge.sim_node``).

May import: puma_osc.ros, puma_osc.control, puma_osc.core, sim_bridge.core.
"""
