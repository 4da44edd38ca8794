"""The web ground station: ``serve_gcs`` serves a live page for one vehicle from its MQTT topics."""

from companion.gcs.config import GcsConfig
from companion.gcs.server import GroundStation, serve_gcs

__all__ = ["GcsConfig", "GroundStation", "serve_gcs"]
