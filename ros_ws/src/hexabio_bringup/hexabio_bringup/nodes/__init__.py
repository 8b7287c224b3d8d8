"""ROS 2 nodes of hexabio_bringup: the recorder and the composed-graph container."""
