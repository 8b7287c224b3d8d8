"""Simulated hexabio rig: legs, specimen and load cell behind the hardware interface."""
