"""Servo and joint load controllers of the hexabio rig."""
