"""sim_bridge: the simulated PUMA 560 (PyBullet) and its ROS 2 node ``sim``.

``sim_bridge.core`` is pure (May import: puma_osc.core, numpy, Pinocchio, pybullet);
``sim_bridge.sim_node`` is on the nodes' floor (may import puma_osc.ros and below).
"""
