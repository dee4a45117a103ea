"""ROS 2 adapters of this package: the only modules that import rclpy or ROS message packages."""
