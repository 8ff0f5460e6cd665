"""sim_bridge: the simulated PUMA 560 plant (PyBullet) and its ROS 2 node."""
