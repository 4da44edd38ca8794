"""Voxel occupancy and the A* geodesic distance (UAV-ON info.geodesic_distance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.world.collision import Occupancy
from sim.world.generator import generate_scene
from tests.world.scenes import box, scene_with

CELL = 2.0


def test_empty_scene_geodesic_equals_euclidean() -> None:
    occ = Occupancy(scene_with(), cell_m=CELL, ceiling_up_m=30.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = (*rng.uniform(-25.0, 25.0, 2), -rng.uniform(3.0, 25.0))
        b = (*rng.uniform(-25.0, 25.0, 2), -rng.uniform(3.0, 25.0))
        geo, euc = occ.geodesic_distance_m(a, b), math.dist(a, b)
        assert euc - 1e-9 <= geo <= euc + CELL


def test_geodesic_goes_around_a_wall() -> None:
    # Wall across n in [-1, 1], e in [-15, 15], higher than the grid ceiling.
    occ = Occupancy(scene_with(box(0.0, 0.0, 2.0, 30.0, 60.0)), cell_m=CELL, ceiling_up_m=30.0)
    start, goal = (-10.0, 0.0, -5.0), (10.0, 0.0, -5.0)
    geo = occ.geodesic_distance_m(start, goal)
    # Around an end of the wall, which is inflated by the voxel margin: at least 2 * hypot(10 - 1, 15).
    assert geo >= 2 * math.hypot(9.0, 15.0)
    assert geo <= 1.25 * 2 * math.hypot(10.0, 16.0 + occ.config.inflate_m + CELL)
    # A low wall is flown over instead: shorter than going around, longer than straight.
    low = Occupancy(scene_with(box(0.0, 0.0, 2.0, 30.0, 6.0)), cell_m=CELL, ceiling_up_m=30.0)
    over = low.geodesic_distance_m(start, goal)
    assert math.dist(start, goal) < over < geo


def test_unreachable_is_infinite() -> None:
    walls = [
        box(0.0, 12.0, 26.0, 2.0, 60.0),
        box(0.0, -12.0, 26.0, 2.0, 60.0),
        box(12.0, 0.0, 2.0, 26.0, 60.0),
        box(-12.0, 0.0, 2.0, 26.0, 60.0),
    ]
    occ = Occupancy(scene_with(*walls), cell_m=CELL, ceiling_up_m=30.0)
    assert occ.geodesic_distance_m((0.0, 0.0, -5.0), (25.0, 25.0, -5.0)) == math.inf
    assert math.isfinite(occ.geodesic_distance_m((0.0, 0.0, -5.0), (5.0, 5.0, -8.0)))
    solid = Occupancy(scene_with(box(0.0, 0.0, 40.0, 40.0, 60.0)), cell_m=CELL, ceiling_up_m=30.0)
    assert solid.geodesic_distance_m((-25.0, -25.0, -5.0), (0.0, 0.0, -5.0)) == math.inf


def test_voxels_cover_primitives_and_ground() -> None:
    occ = Occupancy(scene_with(box(5.0, 5.0, 4.0, 4.0, 10.0)), cell_m=CELL, ceiling_up_m=30.0)
    assert not occ.is_free(5.0, 5.0, -5.0)
    assert not occ.is_free(-10.0, -10.0, -0.5)
    assert occ.is_free(-10.0, -10.0, -10.0)
    assert occ.is_free(5.0, 5.0, -15.0)
    assert not occ.is_free(5.0, 5.0, -35.0)  # above the ceiling: outside the grid


def test_generated_scene_geodesic_at_least_euclidean() -> None:
    scene = generate_scene(5, "city_street")
    occ = Occupancy(scene, half_extent_m=60.0)
    rng = np.random.default_rng(2)
    finite = 0
    for _ in range(15):
        a = (*rng.uniform(-45.0, 45.0, 2), -25.0)
        b = (*rng.uniform(-45.0, 45.0, 2), -float(rng.uniform(1.0, 10.0)))
        geo = occ.geodesic_distance_m(a, b)
        assert geo >= math.dist(a, b) - 1e-9
        finite += math.isfinite(geo)
    assert finite >= 10


def test_cell_and_ceiling_arguments() -> None:
    occ = Occupancy(scene_with(), cell_m=1.0, ceiling_up_m=12.0)
    assert occ.config.cell_m == 1.0
    assert occ.shape[2] == pytest.approx((12.0 - occ.floor_up_m) / 1.0, abs=1.0)
