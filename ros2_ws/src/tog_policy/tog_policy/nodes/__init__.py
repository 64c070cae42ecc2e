"""ROS 2 nodes of tog_policy (the only modules here that import rclpy)."""
