"""tog_ros: the rclpy plumbing every tog node shares, below the node packages.

Executors and spin threads (``executors``), the intra-process bus (``intra``), the stamp join
(``stamps``, ROS-free), QoS, counts, refusals and endpoint matching (``common``), managed (lifecycle)
nodes and their autostart (``lifecycle``), each node's health on /diagnostics (``diagnostics``), and the
lookup of a graph composition another package registers in the ament index (``composition``).
It imports no tog package: topic names, configs and nodes come from its callers.
"""
