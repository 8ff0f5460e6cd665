"""ROS plumbing: CDR codecs and records, QoS, bags, the node helpers, the topic guard, paths
and domain ids. No control math here.

May import: rclpy and ROS message packages, puma_osc.core, puma_osc.control.
"""
