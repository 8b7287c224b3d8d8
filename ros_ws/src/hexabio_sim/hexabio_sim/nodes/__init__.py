"""ROS 2 nodes of hexabio_sim (thin wrappers around the pure cores)."""
