"""Object geometry as the observer uses it: bounding extents, surface samples and visible fraction.

Scene geometry is (north, east, up); everything here is converted once to world NED (down = -up),
the frame of camera extrinsics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.types import CameraFrame
from sim.world.scene import PARTS_PER_OBJECT, Primitive, PrimitiveKind, SceneObject

FloatArray = npt.NDArray[np.float64]

# Points on a face shared with a neighbouring part count as covered by it.
_INSIDE_EPS_M = 1e-4


@dataclass(frozen=True, slots=True)
class BoundingExtent:
    """Axis-aligned bounding box of an object: centre (NED) and half diagonal."""

    center_ned: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True, slots=True)
class SurfaceSamples:
    """Points on an object's outer surface (NED) with outward unit normals; bottom faces excluded."""

    points_ned: FloatArray
    normals_ned: FloatArray


def _yaw_axes(yaw_deg: float) -> tuple[FloatArray, FloatArray]:
    """The primitive's local x and y axes in (north, east)."""
    a = math.radians(yaw_deg)
    return np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])


def bounding_extent(obj: SceneObject) -> BoundingExtent:
    """Bounding box over all primitives of ``obj`` (a cone or cylinder counts as its enclosing box)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for p in obj.primitives:
        ax, ay = _yaw_axes(p.yaw_deg)
        hx, hy = p.size_x_m / 2.0, p.size_y_m / 2.0
        if p.kind is PrimitiveKind.BOX:
            half_n = abs(ax[0]) * hx + abs(ay[0]) * hy
            half_e = abs(ax[1]) * hx + abs(ay[1]) * hy
        else:
            half_n = half_e = max(hx, hy)
        lo = np.minimum(lo, [p.north_m - half_n, p.east_m - half_e, p.base_up_m])
        hi = np.maximum(hi, [p.north_m + half_n, p.east_m + half_e, p.base_up_m + p.height_m])
    center = (lo + hi) / 2.0
    radius = float(np.linalg.norm(hi - lo) / 2.0)
    return BoundingExtent((float(center[0]), float(center[1]), float(-center[2])), radius)


def _to_world(p: Primitive, local: FloatArray) -> FloatArray:
    """Local (x, y, z-above-base) of a primitive -> world (north, east, up)."""
    ax, ay = _yaw_axes(p.yaw_deg)
    ne = local[:, :1] * ax + local[:, 1:2] * ay + np.array([p.north_m, p.east_m])
    return np.column_stack([ne, local[:, 2] + p.base_up_m])


def _rotate_normals(p: Primitive, local: FloatArray) -> FloatArray:
    ax, ay = _yaw_axes(p.yaw_deg)
    ne = local[:, :1] * ax + local[:, 1:2] * ay
    return np.column_stack([ne, local[:, 2]])


def _box_faces(p: Primitive) -> list[tuple[float, tuple[int, float, int, int]]]:
    """(area, (normal axis, normal sign, in-plane axis a, in-plane axis b)) for top and four sides."""
    sx, sy, h = p.size_x_m, p.size_y_m, p.height_m
    return [
        (sx * sy, (2, 1.0, 0, 1)),
        (sy * h, (0, 1.0, 1, 2)),
        (sy * h, (0, -1.0, 1, 2)),
        (sx * h, (1, 1.0, 0, 2)),
        (sx * h, (1, -1.0, 0, 2)),
    ]


def _sample_box(p: Primitive, n: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    faces = _box_faces(p)
    areas = np.array([a for a, _ in faces])
    which = rng.choice(len(faces), size=n, p=areas / areas.sum())
    half = np.array([p.size_x_m / 2.0, p.size_y_m / 2.0, p.height_m / 2.0])
    local = (rng.random((n, 3)) * 2.0 - 1.0) * half
    normals = np.zeros((n, 3))
    for idx, (_, (axis, sign, _a, _b)) in enumerate(faces):
        sel = which == idx
        local[sel, axis] = sign * half[axis]
        normals[sel, axis] = sign
    local[:, 2] += half[2]
    return _to_world(p, local), _rotate_normals(p, normals)


def _sample_round(p: Primitive, n: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """Cylinder: side and top disc. Cone: lateral surface tapering to the apex."""
    rx, ry, h = p.size_x_m / 2.0, p.size_y_m / 2.0, p.height_m
    r = max(rx, ry)
    theta = rng.random(n) * 2.0 * math.pi
    c, s = np.cos(theta), np.sin(theta)
    if p.kind is PrimitiveKind.CONE:
        # Area density grows linearly with the distance from the apex.
        frac_from_apex = np.sqrt(rng.random(n))
        rad = r * frac_from_apex
        z = h * (1.0 - frac_from_apex)
        local = np.column_stack([rad * c * rx / r, rad * s * ry / r, z])
        normals = np.column_stack([h * c, h * s, np.full(n, r)])
    else:
        side_area, top_area = 2.0 * math.pi * r * h, math.pi * r * r
        on_top = rng.random(n) < top_area / (side_area + top_area)
        rad = np.where(on_top, r * np.sqrt(rng.random(n)), r)
        z = np.where(on_top, h, rng.random(n) * h)
        local = np.column_stack([rad * c * rx / r, rad * s * ry / r, z])
        normals = np.where(on_top[:, None], [0.0, 0.0, 1.0], np.column_stack([c, s, np.zeros(n)]))
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return _to_world(p, local), _rotate_normals(p, normals)


def _surface_area(p: Primitive) -> float:
    if p.kind is PrimitiveKind.BOX:
        return sum(a for a, _ in _box_faces(p))
    r, h = max(p.size_x_m, p.size_y_m) / 2.0, p.height_m
    if p.kind is PrimitiveKind.CONE:
        return math.pi * r * math.hypot(r, h)
    return 2.0 * math.pi * r * h + math.pi * r * r


def inside_primitive(
    p: Primitive, points_neu: FloatArray, eps_m: float = _INSIDE_EPS_M
) -> npt.NDArray[np.bool_]:
    """Whether world (north, east, up) points lie inside or on the surface of ``p``."""
    ax, ay = _yaw_axes(p.yaw_deg)
    rel = points_neu[:, :2] - np.array([p.north_m, p.east_m])
    x, y = rel @ ax, rel @ ay
    z = points_neu[:, 2] - p.base_up_m
    in_height = (z >= -eps_m) & (z <= p.height_m + eps_m)
    hx, hy = p.size_x_m / 2.0, p.size_y_m / 2.0
    if p.kind is PrimitiveKind.BOX:
        return in_height & (np.abs(x) <= hx + eps_m) & (np.abs(y) <= hy + eps_m)
    radial = np.hypot(x / max(hx, 1e-9), y / max(hy, 1e-9))
    if p.kind is PrimitiveKind.CONE:
        limit = 1.0 - np.clip(z, 0.0, p.height_m) / max(p.height_m, 1e-9)
        return in_height & (radial <= limit + eps_m / max(hx, hy, 1e-9))
    return in_height & (radial <= 1.0 + eps_m / max(hx, hy, 1e-9))


def surface_samples(obj: SceneObject, count: int) -> SurfaceSamples:
    """About ``count`` points spread by area over the object's outer surface (deterministic per object).

    Points covered by another primitive of the same object (a face joined to a neighbouring part)
    are dropped: they can never be seen.
    """
    rng = np.random.default_rng(obj.object_id)
    prims = [p for p in obj.primitives if p.height_m > 0.0 and p.size_x_m > 0.0 and p.size_y_m > 0.0]
    if not prims:
        return SurfaceSamples(np.zeros((0, 3)), np.zeros((0, 3)))
    areas = np.array([_surface_area(p) for p in prims])
    per_prim = np.maximum(1, np.round(count * areas / areas.sum()).astype(int))
    pts_list, nrm_list = [], []
    for i, (p, n) in enumerate(zip(prims, per_prim, strict=True)):
        pts, nrm = (
            _sample_box(p, int(n), rng) if p.kind is PrimitiveKind.BOX else _sample_round(p, int(n), rng)
        )
        keep = np.ones(len(pts), dtype=bool)
        for j, other in enumerate(prims):
            if j != i:
                keep &= ~inside_primitive(other, pts)
        pts_list.append(pts[keep])
        nrm_list.append(nrm[keep])
    pts_neu, nrm_neu = np.concatenate(pts_list), np.concatenate(nrm_list)
    flip = np.array([1.0, 1.0, -1.0])
    return SurfaceSamples(pts_neu * flip, nrm_neu * flip)


def apparent_size_deg(radius_m: float | FloatArray, distance_m: float | FloatArray) -> FloatArray:
    """Angular diameter of a bounding extent of half-diagonal ``radius_m`` seen from ``distance_m``."""
    return np.degrees(2.0 * np.arctan2(radius_m, distance_m))


def visible_fraction(
    frame: CameraFrame,
    samples: SurfaceSamples,
    object_id: int,
    instance_id: npt.NDArray[np.int32],
    depth_tolerance_m: float,
    depth_tolerance_fraction: float,
) -> float:
    """Share of the camera-facing sample points that fall inside the image and are not occluded.

    A point is unoccluded when its range does not exceed the frame's depth at its pixel by more than
    the tolerance, or when that pixel shows the object itself (the frame's instance id image).
    """
    if len(samples.points_ned) == 0:
        return 0.0
    tf = frame.tf_camera_to_world
    cam = tf[:3, 3]
    to_cam = cam - samples.points_ned
    facing = np.einsum("ij,ij->i", to_cam, samples.normals_ned) > 0.0
    n_facing = int(facing.sum())
    if n_facing == 0:
        return 0.0
    rel = -to_cam[facing]
    local = rel @ tf[:3, :3]
    k = frame.depth_intrinsics
    z = local[:, 2]
    ahead = z > 1e-6
    safe_z = np.where(ahead, z, 1.0)
    col = np.floor(k.fx * local[:, 0] / safe_z + k.cx)
    row = np.floor(k.fy * local[:, 1] / safe_z + k.cy)
    inside = ahead & (col >= 0) & (col < k.width) & (row >= 0) & (row < k.height)
    if not inside.any():
        return 0.0
    r_i, c_i = row[inside].astype(np.intp), col[inside].astype(np.intp)
    rng_m = np.linalg.norm(rel[inside], axis=1)
    depth = frame.depth_m[r_i, c_i]
    unoccluded = rng_m <= depth + depth_tolerance_m + depth_tolerance_fraction * rng_m
    unoccluded |= instance_id[r_i, c_i] // PARTS_PER_OBJECT == object_id
    return float(unoccluded.sum()) / n_facing
