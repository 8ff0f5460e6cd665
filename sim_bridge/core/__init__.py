"""The pure part of the simulator: the PyBullet plant and the checks of torque commands.

No rclpy, no ROS message package, no matplotlib here (test/test_purity.py walks the folder);
``sim_bridge.sim_node`` is the thin ROS node around it.
"""
