"""Trial bags and the recorder's core.

rosbag2 (MCAP) written and read with rosbags, recovery of an unfinished bag, the vectorised
CDR of the offline runner, the recorder's topics and status (no rclpy; the recorder node is
nodes/recorder_node.py).
"""
