"""The in-process lab: SITL plant and autopilot core wired in one process (paper scenarios,
benchmarks, the fuzz harness), and the orchestration of the real processes (demo, stack tests).

The lab may import everything; nothing imports the lab (import-linter contracts in pyproject.toml).
"""
