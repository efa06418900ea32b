"""Autopilot side: depth estimation, trajectories and depth controllers (I/O-free core)."""
