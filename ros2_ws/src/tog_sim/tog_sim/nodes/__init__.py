"""Thin ROS 2 adapters over the ROS-free core. Only modules in this subpackage import rclpy."""
