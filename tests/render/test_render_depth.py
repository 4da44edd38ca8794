"""Depth, ids and orientation of both backends against exact ray casts."""

from __future__ import annotations

import numpy as np
import pytest
from render_analytic import (
    TinyScene,
    box,
    cylinder,
    flat_terrain,
    frame_rays,
    ids_of,
    ray_box,
    ray_cylinder,
    ray_plane_up,
    single,
)

from companion.testing import Box, render_frame
from companion.types import Pose
from sim.render import make_renderer
from sim.world.scene import SKY_ID, encode_instance

pytestmark = pytest.mark.render

SIZE = (96, 96)
TESTING_BOXES = (
    Box(18.0, 0.0, 2.0, 3.0, 0.0, 6.0),
    Box(12.0, 9.0, 1.5, 1.5, 0.0, 3.0),
    Box(-10.0, -6.0, 4.0, 2.0, 0.0, 9.0),
    Box(3.0, 14.0, 1.0, 5.0, 2.0, 4.0),
)
POSES = (Pose(0.0, 0.0, -5.0, 0.0), Pose(1.5, -2.0, -12.0, 37.0), Pose(-3.0, 4.0, -2.5, -120.0))


def boxes_scene(ground_up_m: float = 0.0) -> TinyScene:
    objects = tuple(
        single(
            k + 2,
            box(
                b.north_m,
                b.east_m,
                2 * b.half_north_m,
                2 * b.half_east_m,
                b.top_up_m - b.bottom_up_m,
                base=b.bottom_up_m,
            ),
        )
        for k, b in enumerate(TESTING_BOXES)
    )
    return TinyScene(flat_terrain(up_m=ground_up_m), objects)


def test_depth_and_ids_match_the_analytic_box_caster(backend: str) -> None:
    with make_renderer(boxes_scene(), backend, rgb_size=None, depth_size=SIZE) as renderer:
        for pose in POSES:
            views = renderer.render(pose, timestamp_us=123)
            for name, frame in views.frames.items():
                ref = render_frame(pose, name, TESTING_BOXES, size=SIZE[0])
                assert frame.depth_m.shape == ref.depth_m.shape and frame.depth_m.dtype == np.float32
                assert frame.instance_id is not None and frame.instance_id.dtype == np.int32
                assert frame.timestamp_us == 123 and frame.depth_intrinsics == ref.depth_intrinsics
                np.testing.assert_allclose(frame.tf_camera_to_world, ref.tf_camera_to_world)
                same_id = ids_of(frame) == ref.instance_id
                assert same_id.mean() >= 0.99, (pose, name, same_id.mean())
                err = np.abs(frame.depth_m - ref.depth_m)[same_id]
                assert np.median(err) <= 0.01 and np.quantile(err, 0.99) <= 0.05, (pose, name)


def test_yawed_box_and_cylinder_depth(backend: str) -> None:
    prims = (box(15.0, -4.0, 6.0, 2.0, 5.0, yaw_deg=30.0), cylinder(12.0, 5.0, 2.0, 4.0))
    scene = TinyScene(flat_terrain(), tuple(single(k + 2, p) for k, p in enumerate(prims)))
    casters = (ray_box, ray_cylinder)
    pose = Pose(0.0, 0.0, -3.0, 0.0)
    with make_renderer(scene, backend, rgb_size=None, depth_size=SIZE) as renderer:
        frame = renderer.render(pose)["front"]
    origin, dirs = frame_rays(frame)
    for k, (prim, caster) in enumerate(zip(prims, casters, strict=True)):
        mask = ids_of(frame) == encode_instance(k + 2, 0)
        assert mask.sum() > 100
        t = caster(origin, dirs, prim)
        hit = mask & np.isfinite(t)
        assert hit.sum() / mask.sum() > 0.85  # the faceted silhouette pokes out by <= 0.7 % of r
        err = np.abs(frame.depth_m - t)[hit]
        assert np.median(err) <= 0.01, (prim.kind, np.median(err))


def test_flat_ground_depth_and_terrain_id(backend: str) -> None:
    scene = TinyScene(flat_terrain(up_m=2.0, surface=1), ())
    pose = Pose(5.0, -5.0, -10.0, 15.0)
    with make_renderer(scene, backend, rgb_size=None, depth_size=SIZE) as renderer:
        views = renderer.render(pose)
    for frame in views.frames.values():
        origin, dirs = frame_rays(frame)
        t = ray_plane_up(origin, dirs, 2.0)
        ground = t < frame.max_range_m - 0.5
        assert np.all(ids_of(frame)[ground] == encode_instance(1, 1))
        assert np.median(np.abs(frame.depth_m - t)[ground]) <= 0.01


def test_every_id_pixel_has_the_distance_to_its_object(backend: str) -> None:
    scene = boxes_scene()
    pose = POSES[1]
    with make_renderer(scene, backend, rgb_size=None, depth_size=SIZE) as renderer:
        views = renderer.render(pose)
    for frame in views.frames.values():
        origin, dirs = frame_rays(frame)
        for obj in scene.objects:
            mask = ids_of(frame) == encode_instance(obj.object_id, 0)
            if mask.sum() < 20:
                continue
            t = ray_box(origin, dirs, obj.primitives[0])
            agree = np.abs(frame.depth_m - t)[mask] <= 0.02
            assert agree.mean() >= 0.97, (frame.name, obj.object_id, agree.mean())


@pytest.mark.parametrize("rgb_size", [(32, 32), SIZE, None], ids=["own-rgb-size", "shared-size", "no-rgb"])
def test_sky_is_id_zero_at_max_range(backend: str, rgb_size: tuple[int, int] | None) -> None:
    """Drawn by a sky pass with RGB at the depth's size; without it (a depth pass of its own), the
    clear's range and the ids set after readback."""
    scene = TinyScene(flat_terrain(half_extent_m=40.0), ())
    with make_renderer(scene, backend, rgb_size=rgb_size, depth_size=SIZE, max_range_m=60.0) as renderer:
        views = renderer.render(Pose(0.0, 0.0, -20.0, 0.0))
    front = views["front"]
    origin, dirs = frame_rays(front)
    upward = dirs[..., 2] < -0.01
    assert upward.sum() > 1000
    assert np.all(ids_of(front)[upward] == SKY_ID)
    assert np.all(front.depth_m[upward] == np.float32(60.0))
    beyond = (~upward) & (ray_plane_up(origin, dirs, 0.0) > 61.0)
    assert beyond.sum() > 100, "ground farther than the range must read as sky"
    assert np.all(ids_of(front)[beyond] == SKY_ID) and np.all(front.depth_m[beyond] == np.float32(60.0))
    assert front.depth_m.max() == np.float32(60.0)


def test_image_orientation(backend: str) -> None:
    # Yaw 90: the vehicle faces east; an object to its right is south of it, one ahead is east.
    ahead_right = single(2, box(-8.0, 20.0, 2.0, 2.0, 8.0))
    ahead_below = single(3, box(0.0, 6.0, 1.0, 1.0, 0.5))
    left_of_vehicle = single(4, box(20.0, 0.0, 2.0, 2.0, 8.0))
    right_of_vehicle = single(5, box(-20.0, 0.0, 2.0, 2.0, 8.0))
    scene = TinyScene(flat_terrain(), (ahead_right, ahead_below, left_of_vehicle, right_of_vehicle))
    with make_renderer(scene, backend, rgb_size=None, depth_size=SIZE) as renderer:
        views = renderer.render(Pose(0.0, 0.0, -10.0, 90.0))
    w = SIZE[0]

    def columns_rows(view: str, object_id: int) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = np.nonzero(ids_of(views[view]) == encode_instance(object_id, 0))
        assert rows.size > 0, (view, object_id)
        return cols, rows

    cols, _ = columns_rows("front", 2)
    assert cols.min() > w / 2, "an object to the right appears in the right half of the front image"
    cols, _ = columns_rows("right", 5)
    assert abs(cols.mean() - w / 2) < w / 4, "the right camera looks at it"
    _, rows = columns_rows("down", 3)
    assert rows.max() < w / 2, "down camera: forward is the image top"
    cols, _ = columns_rows("left", 4)
    assert abs(cols.mean() - w / 2) < w / 4, "the left camera looks north when the vehicle faces east"
