"""Preload optimiser and inverse dynamics for the redundant leg of the hexabio rig."""
