"""Shared definitions of depthpilot: typed configuration helpers and (later) the wire contract.

Nothing here does I/O at import time.
"""
