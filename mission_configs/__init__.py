"""The packaged mission configs (installed as ``companion.mission_configs``; see companion/resources.py)."""
