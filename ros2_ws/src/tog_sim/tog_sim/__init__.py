"""tog_sim: the ROS-free simulation core of tog (model, scene, OSC, batched env).

Nothing in this package's core modules imports rclpy; the ROS nodes live in ``tog_sim.nodes``.
"""

__version__ = "0.1.0"
