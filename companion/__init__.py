"""AeroBelief: aerial object-goal navigation on a MAVLink autopilot."""

__version__ = "0.1.0"
