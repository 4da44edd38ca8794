"""Exact ray casts against single primitives and test scenes built directly from scene types."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.geometry import unit_rays
from companion.types import CameraFrame
from sim.world.scene import ObjectKind, Primitive, PrimitiveKind, SceneObject, Terrain

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TinyScene:
    terrain: Terrain
    objects: tuple[SceneObject, ...]


def flat_terrain(
    half_extent_m: float = 150.0, cell_m: float = 10.0, up_m: float = 0.0, surface: int = 0
) -> Terrain:
    n = round(2 * half_extent_m / cell_m)
    return Terrain(
        origin_north_m=-half_extent_m,
        origin_east_m=-half_extent_m,
        cell_m=cell_m,
        heights_up_m=np.full((n, n), up_m, np.float32),
        surface=np.full((n, n), surface, np.uint8),
        colors_rgb=np.full((n, n, 3), 100, np.uint8),
        surface_names=("grass", "road"),
    )


def single(object_id: int, prim: Primitive) -> SceneObject:
    return SceneObject(object_id, "thing", ObjectKind.CATALOGUE, (prim,))


def ids_of(frame: CameraFrame) -> npt.NDArray[np.int32]:
    assert frame.instance_id is not None, "simulated frames carry instance ids"
    return frame.instance_id


def frame_rays(frame: CameraFrame) -> tuple[F64, F64]:
    """World origin (3,) and unit directions (H, W, 3) of a frame's depth pixels."""
    tf = frame.tf_camera_to_world
    return tf[:3, 3], unit_rays(frame.depth_intrinsics) @ tf[:3, :3].T


def ray_plane_up(origin: F64, dirs: F64, up_m: float) -> F64:
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-up_m - origin[2]) / dirs[..., 2]
    return np.where((t > 0) & np.isfinite(t), t, np.inf)


def ray_box(origin: F64, dirs: F64, p: Primitive) -> F64:
    """Slab test in the box's yawed frame."""
    yaw = math.radians(p.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world NED -> box local
    centre = np.array([p.north_m, p.east_m, -(p.base_up_m + p.height_m / 2)])
    o = rot @ (origin - centre)
    d = dirs @ rot.T
    half = np.array([p.size_x_m, p.size_y_m, p.height_m]) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((tmax >= np.maximum(tmin, 0)) & (tmin > 0), tmin, np.inf)


def ray_cylinder(origin: F64, dirs: F64, p: Primitive) -> F64:
    """Vertical finite cylinder (radius size_x/2) with caps."""
    r = p.size_x_m / 2
    top_down, bottom_down = -(p.base_up_m + p.height_m), -p.base_up_m
    ox, oy = origin[0] - p.north_m, origin[1] - p.east_m
    dx, dy, dz = dirs[..., 0], dirs[..., 1], dirs[..., 2]
    a = dx * dx + dy * dy
    b = 2 * (ox * dx + oy * dy)
    cc = ox * ox + oy * oy - r * r
    disc = b * b - 4 * a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    z = origin[2] + t_side * dz
    side_ok = (disc >= 0) & (a > 1e-12) & (t_side > 0) & (z >= top_down) & (z <= bottom_down)
    best = np.where(side_ok, t_side, np.inf)
    for cap in (top_down, bottom_down):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (cap - origin[2]) / dz
        x, y = ox + t * dx, oy + t * dy
        ok = (t > 0) & np.isfinite(t) & (x * x + y * y <= r * r)
        best = np.where(ok & (t < best), t, best)
    return best


def box(
    north: float, east: float, sx: float, sy: float, h: float, yaw_deg: float = 0.0, base: float = 0.0
) -> Primitive:
    return Primitive(PrimitiveKind.BOX, north, east, base, sx, sy, h, yaw_deg=yaw_deg)


def cylinder(north: float, east: float, diameter: float, h: float, base: float = 0.0) -> Primitive:
    return Primitive(PrimitiveKind.CYLINDER, north, east, base, diameter, diameter, h)
