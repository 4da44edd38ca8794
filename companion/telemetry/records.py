"""World-frame readings of a decision record (``companion.mission.decision_record``): the pose, the
hotspots and the committed region, for the live link and for replay alike."""

from __future__ import annotations

import math
from typing import Any

from companion.coverage.guidance import CENTRE
from companion.telemetry.contract import CommittedDirection, HotspotPart
from companion.types import Pose


def record_pose(record: dict[str, Any], key: str = "pose") -> Pose:
    p = record[key]
    return Pose(float(p["north_m"]), float(p["east_m"]), float(p["down_m"]), float(p["yaw_deg"]))


def hotspots_world(record: dict[str, Any]) -> list[HotspotPart]:
    """The record's hotspots (bearing and distance from the step's pose) placed in the world."""
    pose = record_pose(record)
    out = []
    for h in record.get("hotspots", ()):
        b = math.radians(float(h["bearing_deg"]))
        d = float(h["distance_m"])
        dn, de = pose.body_to_world(d * math.cos(b), d * math.sin(b))
        out.append(
            HotspotPart(
                north_m=pose.north_m + dn,
                east_m=pose.east_m + de,
                bearing_deg=float(h["bearing_deg"]),
                distance_m=d,
                score=float(h["score"]),
                evidence=float(h.get("evidence", 0.0)),
            )
        )
    return out


def committed_world(record: dict[str, Any], bin_size_m: float) -> CommittedDirection | None:
    """The committed egocentric bin (row 0 farthest ahead, column 0 farthest left) in the world; None
    when the step had no guidance or no direction."""
    g = record.get("guidance")
    if not g or g.get("status") == "none":
        return None
    row, col = (int(v) for v in g["bin"])
    pose = record_pose(record)
    dn, de = pose.body_to_world((CENTRE - row) * bin_size_m, (col - CENTRE) * bin_size_m)
    return CommittedDirection(
        bin_row=row,
        bin_col=col,
        north_m=pose.north_m + dn,
        east_m=pose.east_m + de,
        status=str(g["status"]),
        action=str(g["action"]),
        score=float(g["score"]),
    )
