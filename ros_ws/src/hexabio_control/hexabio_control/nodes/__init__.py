"""ROS 2 nodes of hexabio_control (thin wrappers around the pure cores)."""
