"""Planner and shared execution backbone parameters (`app:backbone`)."""

from __future__ import annotations

from pydantic import Field

from companion.configbase import StrictModel


class DistanceBands(StrictModel):
    """Metric extents (m) of the coarse distance bands b (`eq:semantic_observation`)."""

    near_m: tuple[float, float] = (0.0, 15.0)
    mid_m: tuple[float, float] = (15.0, 40.0)
    far_m: tuple[float, float] = (40.0, 100.0)

    def extent(self, band: str) -> tuple[float, float]:
        return {"near": self.near_m, "mid": self.mid_m, "far": self.far_m}.get(str(band), (0.0, self.far_m[1]))


class ExecutionConfig(StrictModel):
    collision_margin_m: float = Field(1.5, ge=0)
    """Clearance the swept volume of a motion keeps from any depth return."""
    min_altitude_agl_m: float = Field(3.0, ge=0)
    """Minimum-altitude protection: no descent below this height above ground."""
    max_altitude_agl_m: float = Field(40.0, gt=0)
    """Top of the altitude band."""
    success_radius_m: float = Field(20.0, gt=0)
    """delta: stop succeeds within this 3-D distance of the target."""
    stop_range_margin_m: float = Field(4.0, ge=0)
    """A stop passes only when the estimated 3-D range is within success_radius_m minus this margin."""

