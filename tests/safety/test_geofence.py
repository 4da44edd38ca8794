"""Geofence: signed clearance, margins, segments, inward direction, for convex and non-convex fences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.safety.geofence import Geofence

BOX = Geofence.box(10.0, -5.0, 50.0, 2.0, 40.0)
# An L: the square [0, 20] x [0, 20] without its north-east quarter [10, 20] x [10, 20].
L_SHAPE = Geofence(((0, 0), (0, 20), (10, 20), (10, 10), (20, 10), (20, 0)), 0.0, 30.0)


def test_box_clearance_is_the_signed_distance_to_the_nearest_edge() -> None:
    assert BOX.clearance_m(10.0, -5.0) == pytest.approx(50.0)
    assert BOX.clearance_m(55.0, -5.0) == pytest.approx(5.0)
    assert BOX.clearance_m(70.0, -5.0) == pytest.approx(-10.0)
    assert BOX.clearance_m(70.0, 55.0) == pytest.approx(-math.hypot(10.0, 10.0))
    assert BOX.contains(55.0, -5.0) and BOX.contains(55.0, -5.0, margin_m=5.0)
    assert not BOX.contains(55.0, -5.0, margin_m=5.1)
    assert BOX.vertices_ne[0] == (-40.0, -55.0)
    assert (BOX.min_altitude_agl_m, BOX.max_altitude_agl_m) == (2.0, 40.0)
    assert BOX.is_convex and not L_SHAPE.is_convex


def test_winding_does_not_matter() -> None:
    reversed_l = Geofence(tuple(reversed(L_SHAPE.vertices_ne)), 0.0, 30.0)
    for n, e in [(5, 3), (15, 13), (15, 4), (-1, 5), (9.5, 15)]:
        assert reversed_l.clearance_m(n, e) == pytest.approx(L_SHAPE.clearance_m(n, e))
        assert reversed_l.inward_direction_ne(n, e) == pytest.approx(L_SHAPE.inward_direction_ne(n, e))


def test_non_convex_fence_refuses_a_segment_across_the_notch() -> None:
    assert L_SHAPE.contains(5.0, 15.0) and L_SHAPE.contains(15.0, 5.0)
    assert not L_SHAPE.contains(15.0, 15.0)
    assert not L_SHAPE.segment_inside((8.0, 18.0), (18.0, 8.0))  # cuts the missing quarter
    assert L_SHAPE.segment_inside((2.0, 5.0), (18.0, 5.0), margin_m=1.0)
    # Ends 5 m inside, but the path passes the re-entrant corner (10, 10) at 0.71 m.
    assert not L_SHAPE.segment_inside((5.0, 14.0), (14.0, 5.0), margin_m=1.0)
    assert L_SHAPE.segment_inside((5.0, 14.0), (14.0, 5.0), margin_m=0.5)


def test_box_segments() -> None:
    assert BOX.segment_inside((0.0, 0.0), (40.0, 40.0), margin_m=2.0)
    assert not BOX.segment_inside((0.0, 0.0), (59.0, 0.0), margin_m=2.0)
    assert not BOX.segment_inside((0.0, 0.0), (80.0, 0.0))


def test_inward_direction_points_away_from_the_nearest_edge() -> None:
    assert BOX.inward_direction_ne(58.0, 0.0) == pytest.approx((-1.0, 0.0))
    assert BOX.inward_direction_ne(70.0, 0.0) == pytest.approx((-1.0, 0.0))  # outside: back toward it
    assert BOX.inward_direction_ne(60.0, 0.0) == pytest.approx((-1.0, 0.0))  # on the edge: its normal
    assert BOX.inward_direction_ne(10.0, -54.0) == pytest.approx((0.0, 1.0))


@pytest.mark.parametrize(
    ("vertices", "band", "match"),
    [
        (((0, 0), (1, 1)), (0.0, 10.0), "at least 3"),
        (((0, 0), (1, 1), (1, 1)), (0.0, 10.0), "zero-length"),
        (((0, 0), (1, 1), (2, 2)), (0.0, 10.0), "zero area"),
        (((0, 0), (0, 1), (1, 0)), (10.0, 5.0), "altitude band"),
    ],
)
def test_invalid_fences_are_refused(
    vertices: tuple[tuple[float, float], ...], band: tuple[float, float], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        Geofence(vertices, *band)


coord = st.floats(-5.0, 25.0)


@settings(max_examples=200, deadline=None)
@given(n=coord, e=coord, margin=st.floats(0.0, 3.0))
def test_contains_agrees_with_clearance_and_grid_distance(n: float, e: float, margin: float) -> None:
    c = L_SHAPE.clearance_m(n, e)
    assert L_SHAPE.contains(n, e, margin) == (c >= margin)
    inside = (0 < n < 20 and 0 < e < 10) or (0 < n < 10 and 0 < e < 20)
    if abs(c) > 1e-9:
        assert (c > 0) == inside


@pytest.mark.parametrize("fence", [L_SHAPE, BOX])
def test_contains_points_answers_like_contains_at_margin_zero(fence: Geofence) -> None:
    # A 2.5 m lattice puts many points exactly on edges and vertices; random points fill in between.
    lattice = np.arange(-60.0, 70.0, 2.5)
    north, east = np.meshgrid(lattice, lattice, indexing="ij")
    rng = np.random.default_rng(0)
    north = np.concatenate([north.ravel(), rng.uniform(-60.0, 70.0, 2000)]).reshape(2, -1)
    east = np.concatenate([east.ravel(), rng.uniform(-60.0, 70.0, 2000)]).reshape(2, -1)
    expected = np.array(
        [
            fence.clearance_m(n, e) >= 0.0
            for n, e in zip(north.ravel().tolist(), east.ravel().tolist(), strict=True)
        ]
    )
    assert np.array_equal(fence.contains_points(north, east), expected.reshape(north.shape))


@settings(max_examples=200, deadline=None)
@given(start=st.tuples(coord, coord), end=st.tuples(coord, coord), margin=st.floats(0.0, 2.0))
def test_segment_inside_means_every_sampled_point_keeps_the_margin(
    start: tuple[float, float], end: tuple[float, float], margin: float
) -> None:
    for fence in (L_SHAPE, BOX):
        if fence.segment_inside(start, end, margin):
            for i in range(41):
                t = i / 40
                n, e = start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1])
                assert fence.clearance_m(n, e) >= margin - 1e-9
