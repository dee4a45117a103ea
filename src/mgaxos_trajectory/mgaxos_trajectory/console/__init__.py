"""The operator console's rclpy-free parts (the node is ``console_node``; docs/console.md)."""
