"""ROS 2 nodes of hexabio_kinematics (thin wrappers around the pure cores)."""
