"""ROS 2 nodes of hexabio_preload (thin wrappers around the pure cores)."""
