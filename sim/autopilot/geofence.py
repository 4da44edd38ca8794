"""Geofence of the simulated autopilot: polygons and circles (uploaded as MISSION_TYPE_FENCE items) and the
distance/height limits GF_MAX_HOR_DIST / GF_MAX_VER_DIST, checked in local NED around home."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from companion.geometry import GeoPoint, global_to_local_ne

FENCE_POLYGON_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
FENCE_POLYGON_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
FENCE_CIRCLE_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
FENCE_CIRCLE_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
FENCE_RETURN_POINT = mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT


@dataclass(frozen=True, slots=True)
class FenceItem:
    """One MISSION_ITEM_INT of a fence upload (the fields a fence uses)."""

    command: int
    param1: float
    latitude_deg: float
    longitude_deg: float
    frame: int = mavlink.MAV_FRAME_GLOBAL


@dataclass(frozen=True, slots=True)
class Polygon:
    vertices_ne: tuple[tuple[float, float], ...]
    inclusion: bool

    def contains(self, north_m: float, east_m: float) -> bool:
        """Even-odd ray casting."""
        inside = False
        pts = self.vertices_ne
        j = len(pts) - 1
        for i in range(len(pts)):
            ni, ei = pts[i]
            nj, ej = pts[j]
            if (ei > east_m) != (ej > east_m):
                n_cross = ni + (east_m - ei) * (nj - ni) / (ej - ei)
                if north_m < n_cross:
                    inside = not inside
            j = i
        return inside


@dataclass(frozen=True, slots=True)
class Circle:
    north_m: float
    east_m: float
    radius_m: float
    inclusion: bool

    def contains(self, north_m: float, east_m: float) -> bool:
        return math.hypot(north_m - self.north_m, east_m - self.east_m) <= self.radius_m


class FenceError(ValueError):
    """A fence upload whose items do not form valid polygons and circles."""


class Geofence:
    """The active fence in local NE (metres from home) plus PX4's distance and height limits."""

    def __init__(self, home: GeoPoint) -> None:
        self.home = home
        self.items: tuple[FenceItem, ...] = ()
        self.polygons: tuple[Polygon, ...] = ()
        self.circles: tuple[Circle, ...] = ()

    def load(self, items: tuple[FenceItem, ...]) -> None:
        """Replace the fence by an uploaded item list (raises FenceError and keeps the old one if invalid)."""
        polygons: list[Polygon] = []
        circles: list[Circle] = []
        k = 0
        while k < len(items):
            item = items[k]
            if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
                count = int(item.param1)
                group = items[k : k + count]
                if count < 3 or len(group) < count or any(g.command != item.command for g in group):
                    raise FenceError(f"fence item {k}: polygon of {count} vertices is incomplete")
                vertices = tuple(
                    global_to_local_ne(self.home, g.latitude_deg, g.longitude_deg) for g in group
                )
                polygons.append(Polygon(vertices, item.command == FENCE_POLYGON_INCLUSION))
                k += count
            elif item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
                if item.param1 <= 0:
                    raise FenceError(f"fence item {k}: circle radius must be positive")
                n, e = global_to_local_ne(self.home, item.latitude_deg, item.longitude_deg)
                circles.append(Circle(n, e, item.param1, item.command == FENCE_CIRCLE_INCLUSION))
                k += 1
            elif item.command == FENCE_RETURN_POINT:
                k += 1
            else:
                raise FenceError(f"fence item {k}: command {item.command} is not a fence item")
        self.items = items
        self.polygons = tuple(polygons)
        self.circles = tuple(circles)

    def clear(self) -> None:
        self.items, self.polygons, self.circles = (), (), ()

    def violation(
        self, north_m: float, east_m: float, down_m: float, max_hor_dist_m: float, max_ver_dist_m: float
    ) -> str | None:
        """Why the point is outside the fence, or None. Inside = within any inclusion area (if there are
        any), outside every exclusion area, and within the distance/height limits (0 disables a limit)."""
        if max_hor_dist_m > 0 and math.hypot(north_m, east_m) > max_hor_dist_m:
            return f"over {max_hor_dist_m:.0f} m from home"
        if max_ver_dist_m > 0 and -down_m > max_ver_dist_m:
            return f"over {max_ver_dist_m:.0f} m altitude"
        areas: tuple[Polygon | Circle, ...] = (*self.polygons, *self.circles)
        inclusions = [a for a in areas if a.inclusion]
        if inclusions and not any(a.contains(north_m, east_m) for a in inclusions):
            return "outside inclusion fence"
        if any(a.contains(north_m, east_m) for a in areas if not a.inclusion):
            return "inside exclusion fence"
        return None
