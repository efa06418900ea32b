"""Identify a vehicle's heave dynamics from its own dive logs (``depthpilot-ground identify``).

Pure logic here (the series a log holds, the model, the two estimators, the checks, the plan, the
vehicle file's text); :mod:`identify.cli` reads the logs and writes the files. docs/identification.md.
"""
