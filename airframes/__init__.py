"""The packaged airframes (installed as ``sim.airframes``; see companion/resources.py)."""
