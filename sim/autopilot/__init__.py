"""The SITL autopilot (``python -m sim.autopilot``): JSBSim quad, PX4-like cascade, PX4-speaking MAVLink."""
