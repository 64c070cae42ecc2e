"""ROS 2 nodes of tog_synergy (the only modules here that import rclpy)."""
