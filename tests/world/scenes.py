"""Small hand-built scenes for the world tests: flat (or tilted) terrain plus chosen primitives."""

from __future__ import annotations

import numpy as np

from sim.world.scene import SURFACE_NAMES, ObjectKind, Primitive, PrimitiveKind, Scene, SceneObject, Terrain


def terrain(
    half_m: float = 30.0, cell_m: float = 1.0, slope_north: float = 0.0, up_m: float = 0.0
) -> Terrain:
    """Terrain of +/- half_m with heights ``up_m + slope_north * north`` at the cell centres."""
    n = round(2 * half_m / cell_m)
    centres = -half_m + (np.arange(n) + 0.5) * cell_m
    heights = np.repeat((up_m + slope_north * centres)[:, None], n, axis=1).astype(np.float32)
    return Terrain(
        origin_north_m=-half_m,
        origin_east_m=-half_m,
        cell_m=cell_m,
        heights_up_m=heights,
        surface=np.zeros((n, n), dtype=np.uint8),
        colors_rgb=np.full((n, n, 3), 100, dtype=np.uint8),
        surface_names=SURFACE_NAMES,
    )


def scene_with(*prims: Primitive, half_m: float = 30.0, slope_north: float = 0.0, up_m: float = 0.0) -> Scene:
    objects = tuple(
        SceneObject(2 + k, "building", ObjectKind.BUILDING, (p,), {"color": "gray"})
        for k, p in enumerate(prims)
    )
    return Scene(0, "open", "park", half_m, terrain(half_m, slope_north=slope_north, up_m=up_m), objects)


def box(
    north_m: float,
    east_m: float,
    size_x_m: float,
    size_y_m: float,
    height_m: float,
    yaw_deg: float = 0.0,
    base_up_m: float = 0.0,
) -> Primitive:
    return Primitive(PrimitiveKind.BOX, north_m, east_m, base_up_m, size_x_m, size_y_m, height_m, yaw_deg)


def cylinder(
    north_m: float, east_m: float, diameter_m: float, height_m: float, base_up_m: float = 0.0
) -> Primitive:
    return Primitive(PrimitiveKind.CYLINDER, north_m, east_m, base_up_m, diameter_m, diameter_m, height_m)


def cone(
    north_m: float, east_m: float, diameter_m: float, height_m: float, base_up_m: float = 0.0
) -> Primitive:
    return Primitive(PrimitiveKind.CONE, north_m, east_m, base_up_m, diameter_m, diameter_m, height_m)
