"""Small analytic scenes and observation builders for the belief-map tests."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from companion.belief.belief_map import BeliefMap
from companion.belief.config import BeliefConfig
from companion.config import AblationConfig
from companion.geometry import world_to_pixel
from companion.planning.config import DistanceBands
from companion.testing import Box, render_viewset
from companion.types import VIEW_NAMES, DistanceBand, MatchType, Pose, ViewObservation, ViewSet

ALTITUDE_M = 10.0
DEPTH_PX = 64
POST = Box(30.0, 0.0, 0.5, 0.5, 0.0, 3.0)
"""A small target-like post 30 m north of the origin; its south face is at north 29.5 m."""


def pose(north_m: float = 0.0, east_m: float = 0.0, yaw_deg: float = 0.0) -> Pose:
    return Pose(north_m, east_m, -ALTITUDE_M, yaw_deg)


def views(at: Pose, boxes: Sequence[Box] = (), size: int = DEPTH_PX) -> ViewSet:
    return render_viewset(at, boxes, size=size)


def make_map(config: BeliefConfig | None = None, ablation: AblationConfig | None = None) -> BeliefMap:
    return BeliefMap(config or BeliefConfig(), DistanceBands(), ablation or AblationConfig(), 0.0, 0.0, 50.0)


def claim(
    view: str,
    match: MatchType = MatchType.EXACT,
    confidence: float = 0.9,
    band: DistanceBand = DistanceBand.MID,
    point: tuple[float, float] | None = None,
) -> ViewObservation:
    return ViewObservation(view=view, match=match, confidence=confidence, band=band, target_point_uv=point)


def nothing_seen() -> dict[str, ViewObservation]:
    """A valid 'none' answer for every view."""
    return {v: ViewObservation(view=v) for v in VIEW_NAMES}


def point_at(vs: ViewSet, view: str, north_m: float, east_m: float, up_m: float) -> tuple[float, float]:
    """Normalised image point of a world point in one view (it must be in front of the camera)."""
    u, v, z = world_to_pixel(vs[view], north_m, east_m, -up_m)
    assert z > 0 and 0 <= u < 1 and 0 <= v < 1, (u, v, z)
    return u, v


def north_of_cells(bm: BeliefMap) -> np.ndarray:
    return bm.cell_centers()[0]


def east_of_cells(bm: BeliefMap) -> np.ndarray:
    return bm.cell_centers()[1]
