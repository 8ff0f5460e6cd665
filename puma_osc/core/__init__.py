"""The pure core of puma_osc: the PUMA 560, its operational-space model, goals, bounds, metrics.

Every module in this folder imports the standard library, numpy, Pinocchio (eigenpy) and other
pure modules only: no rclpy, no ROS message package, no matplotlib (test/test_purity.py walks
the folder).
"""
