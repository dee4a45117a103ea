"""Teleoperation, rclpy-free: hand-controller inputs -> task targets (node: ``teleop_node``)."""
