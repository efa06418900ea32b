"""Shared definitions of depthpilot: the wire contract, MAVLink and Zenoh endpoints, typed config.

Nothing here does I/O at import time.
"""
