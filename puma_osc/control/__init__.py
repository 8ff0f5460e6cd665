"""Control laws of the servo level, pure numpy (no rclpy): sliding (eqs. 14-35) and PD laws."""
