"""ROS plumbing of puma_osc: QoS profiles, message <-> array conversion. No control math here."""
