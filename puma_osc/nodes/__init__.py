"""The ROS 2 nodes of puma_osc: thin wrappers of the pure math (message -> arrays -> message)."""
