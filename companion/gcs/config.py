"""Ground-station server settings."""

from __future__ import annotations

from pydantic import Field

from companion.configbase import StrictModel


class GcsConfig(StrictModel):
    trajectory_points: int = Field(5000, ge=2)
    """Poses kept for the trajectory (oldest dropped)."""
    trajectory_min_step_m: float = Field(0.2, ge=0)
    """A pose joins the trajectory when it is at least this far from the last one kept."""
    events_kept: int = Field(200, ge=1)
    """Recent events sent to a page that (re)connects."""
    client_queue: int = Field(256, ge=8)
    """Updates waiting for one browser; a page that falls this far behind is disconnected (and resyncs)."""
    heartbeat_s: float = Field(15.0, gt=0)
    """SSE comment sent this often so proxies and browsers keep the stream open."""
    command_timeout_s: float = Field(5.0, gt=0)
    """How long a command button waits for the vehicle's reply."""
    reconnect_s: float = Field(1.0, gt=0)
    """Delay between broker reconnection attempts."""
    max_header_bytes: int = Field(16384, ge=1024)
    max_body_bytes: int = Field(4096, ge=256)
    issuer: str = Field("gcs", max_length=64)
    """``issuer`` of the commands this station signs."""
