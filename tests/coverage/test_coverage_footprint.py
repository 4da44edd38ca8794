"""F^d and F^h from rendered depth views: extent, range and occlusion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion.coverage.config import FootprintConfig
from companion.coverage.footprint import Footprint, footprints
from companion.geometry import GridMap
from companion.testing import Box, render_viewset
from companion.types import Pose, ViewSet

CFG = FootprintConfig()
GRID = GridMap(-60.0, -60.0, 0.5, 240, 240)


def _masks(views: ViewSet) -> tuple[np.ndarray, np.ndarray]:
    f_down, f_horizontal = footprints(views, CFG)
    return f_down.rasterise(GRID), f_horizontal.rasterise(GRID)


def _at(mask: np.ndarray, north_m: float, east_m: float) -> bool:
    i, j = GRID.world_to_cell(north_m, east_m)
    return bool(mask[i, j])


def _only(views: ViewSet, *names: str) -> ViewSet:
    return ViewSet(views.pose, {n: views.frames[n] for n in names}, views.timestamp_us)


def test_downward_footprint_is_the_ground_square_under_a_90_degree_camera() -> None:
    altitude_m = 12.0
    mask_d, _ = _masks(render_viewset(Pose(3.0, -4.0, -altitude_m, 20.0), size=128))
    area_m2 = mask_d.sum() * GRID.resolution_m**2
    # Rotated by the yaw, the square keeps its area (2 h)^2.
    assert area_m2 == pytest.approx((2 * altitude_m) ** 2, rel=0.08)
    assert _at(mask_d, 3.0, -4.0)
    assert not _at(mask_d, 3.0 + altitude_m + 3.0, -4.0)


def test_horizontal_footprint_spans_from_the_lower_edge_of_view_to_the_range_cap() -> None:
    altitude_m = 10.0
    _, mask_h = _masks(_only(render_viewset(Pose(0.0, 0.0, -altitude_m, 0.0), size=128), "front"))
    assert _at(mask_h, 20.0, 0.0)
    assert _at(mask_h, CFG.horizontal_range_m - 1.0, 0.0)
    assert not _at(mask_h, CFG.horizontal_range_m + 2.0, 0.0)
    assert not _at(mask_h, altitude_m - 2.0, 0.0)  # under the lower edge of the front view
    assert not _at(mask_h, -20.0, 0.0)  # behind the camera
    assert not _at(mask_h, 20.0, 25.0)  # outside the 90 degree field of view


def test_nothing_is_seen_behind_a_tall_occluder() -> None:
    wall = Box(15.0, 0.0, 1.0, 6.0, 0.0, 30.0)
    _, mask_h = _masks(_only(render_viewset(Pose(0.0, 0.0, -10.0, 0.0), [wall], size=128), "front"))
    for north_m in (18.0, 22.0, 28.0):
        assert not _at(mask_h, north_m, 0.0)
    assert _at(mask_h, 12.0, 0.0)  # in front of the wall
    assert _at(mask_h, 25.0, 15.0)  # beside it, line of sight clear


def test_ground_beyond_a_low_obstacle_is_seen_but_not_its_shadow() -> None:
    # Camera 12 m up, obstacle top 4 m at 10-12 m: the shadow ends at 12 * 12 / 8 = 18 m.
    low = Box(11.0, 0.0, 1.0, 6.0, 0.0, 4.0)
    _, mask_h = _masks(_only(render_viewset(Pose(0.0, 0.0, -12.0, 0.0), [low], size=256), "front"))
    assert not _at(mask_h, 14.0, 0.0)
    assert not _at(mask_h, 16.5, 0.0)
    assert _at(mask_h, 24.0, 0.0)


def test_downward_shadow_of_a_tall_box_is_cut_out() -> None:
    # Camera 20 m up, box top 10 m with its far face at north 9: ground up to 18 m is hidden.
    tower = Box(8.0, 0.0, 1.0, 3.0, 0.0, 10.0)
    mask_d, _ = _masks(_only(render_viewset(Pose(0.0, 0.0, -20.0, 0.0), [tower], size=256), "down"))
    assert not _at(mask_d, 13.0, 0.0)
    assert not _at(mask_d, 16.0, 0.0)
    assert _at(mask_d, -13.0, 0.0)  # same distance on the open side
    assert _at(mask_d, 13.0, 10.0)  # beside the shadow


def test_missing_views_give_empty_footprints() -> None:
    views = render_viewset(Pose(0.0, 0.0, -10.0, 0.0), size=32)
    f_down, f_horizontal = footprints(ViewSet(views.pose, {}, 0), CFG)
    assert f_down.bounds() is None and f_horizontal.bounds() is None
    f_down, f_horizontal = footprints(_only(views, "front"), CFG)
    assert f_down.bounds() is None and f_horizontal.bounds() is not None


def test_box_footprint_rasterises_to_its_cells() -> None:
    mask = Footprint.box(0.0, 10.0, -5.0, 5.0).rasterise(GRID)
    # Boundary cells count (OpenCV fills inclusively): at most one extra row and column.
    assert 20 * 20 <= mask.sum() <= 21 * 21
    assert _at(mask, 5.0, 0.0) and not _at(mask, 12.0, 0.0)


def test_footprints_of_the_same_frames_are_shared_and_of_new_frames_recomputed() -> None:
    from companion.coverage import footprint as fp

    first = render_viewset(Pose(0.0, 0.0, -10.0, 0.0), (Box(20.0, 0.0, 4.0, 4.0, 0.0, 15.0),), size=96)
    again = ViewSet(first.pose, dict(first.frames), first.timestamp_us)  # another set, the same frames
    assert footprints(again, CFG) is footprints(first, CFG)
    moved = render_viewset(Pose(5.0, 0.0, -10.0, 0.0), (Box(20.0, 0.0, 4.0, 4.0, 0.0, 15.0),), size=96)
    cached = footprints(moved, CFG)
    uncached = fp._footprints(moved, CFG)
    for a, b in zip(cached, uncached, strict=True):
        assert np.array_equal(a.rasterise(GRID), b.rasterise(GRID))
    assert not np.array_equal(cached[1].rasterise(GRID), footprints(first, CFG)[1].rasterise(GRID))
    # Another configuration is another answer, not the cached one.
    shorter = FootprintConfig(horizontal_range_m=CFG.horizontal_range_m / 2)
    cached = footprints(moved, CFG)
    capped = footprints(moved, shorter)  # F^d and the column ranges shared with the call above
    assert capped[0] is cached[0]
    assert capped[1].rasterise(GRID).sum() < cached[1].rasterise(GRID).sum()
    for a, b in zip(capped, fp._footprints(moved, shorter), strict=True):
        assert np.array_equal(a.rasterise(GRID), b.rasterise(GRID))
    # Any other difference computes everything anew.
    stricter = FootprintConfig(ground_tolerance_m=CFG.ground_tolerance_m / 2)
    assert footprints(moved, stricter)[0] is not cached[0]
    # A pose met again: new frames (new timestamps) holding the images of the first render, read-only
    # as sim.render keeps them.
    kept = render_viewset(Pose(0.0, 0.0, -10.0, 0.0), (Box(20.0, 0.0, 4.0, 4.0, 0.0, 15.0),), size=96)
    for f in kept.frames.values():
        for image in (f.depth_m, f.instance_id):
            assert image is not None
            image.setflags(write=False)
    met_again = ViewSet(
        kept.pose, {n: dataclasses.replace(f, timestamp_us=9) for n, f in kept.frames.items()}, 9
    )
    assert footprints(met_again, CFG) is footprints(kept, CFG)
    # Writable images could be refilled in place: each frame is then its own key.
    refilled = ViewSet(
        first.pose, {n: dataclasses.replace(f, timestamp_us=9) for n, f in first.frames.items()}, 9
    )
    assert footprints(refilled, CFG) is not footprints(first, CFG)
    # Equal images in other arrays are other images to the cache: computed, and equal.
    copied = ViewSet(
        first.pose, {n: dataclasses.replace(f, depth_m=f.depth_m.copy()) for n, f in first.frames.items()}, 9
    )
    recomputed = footprints(copied, CFG)
    assert recomputed is not footprints(first, CFG)
    for a, b in zip(recomputed, footprints(first, CFG), strict=True):
        assert np.array_equal(a.rasterise(GRID), b.rasterise(GRID))
