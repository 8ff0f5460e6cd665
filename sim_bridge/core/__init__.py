"""The pure part of the simulator: the PyBullet plant, the checks of torque commands, the
obstacles' bodies, the parameter table, the lockstep protocol and the watchdog.

May import: the standard library, numpy, Pinocchio, pybullet and puma_osc.core; no rclpy, no
ROS message package, no matplotlib (test/test_purity.py walks the folder).
"""
