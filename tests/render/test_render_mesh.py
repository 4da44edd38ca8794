"""Triangulation and culling helpers (NumPy only, except the crack check that casts rays with embree)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from render_analytic import TinyScene, box, cylinder, flat_terrain, single

from companion.geometry import DEFAULT_MOUNTS, tf_camera_to_world, unit_rays
from companion.types import CameraIntrinsics, Pose
from sim.render.camera import draw_ranges, frustum_visible
from sim.render.config import RenderConfig
from sim.render.mesh import TERRAIN_LOOKUP, build_scene_mesh
from sim.world.scene import Primitive, PrimitiveKind, Terrain, encode_instance


def test_box_corners_follow_the_yaw_convention() -> None:
    # Yaw 90: the box's size_x axis points east.
    scene = TinyScene(
        flat_terrain(cell_m=50.0), (single(2, box(10.0, 20.0, 4.0, 2.0, 3.0, yaw_deg=90.0, base=1.0)),)
    )
    mesh = build_scene_mesh(scene, RenderConfig())
    pts = mesh.vertices_ned[mesh.instance_ids == encode_instance(2, 0)]
    np.testing.assert_allclose(pts.min(axis=0), [9.0, 18.0, -4.0], atol=1e-5)
    np.testing.assert_allclose(pts.max(axis=0), [11.0, 22.0, -1.0], atol=1e-5)


@pytest.mark.parametrize("segments", [8, 16, 24])
def test_cylinder_mean_radial_distance_is_the_true_radius(segments: int) -> None:
    prim = cylinder(0.0, 0.0, 2.0, 1.0)
    config = RenderConfig(cylinder_segments=segments)
    mesh = build_scene_mesh(TinyScene(flat_terrain(cell_m=50.0), (single(2, prim),)), config)
    pts = mesh.vertices_ned[mesh.instance_ids == 32]
    rim = np.unique(np.round(pts[pts[:, 2] == 0.0][:, :2], 9), axis=0)
    rim = rim[np.hypot(rim[:, 0], rim[:, 1]) > 0.5]
    assert len(rim) == segments
    rim = rim[np.argsort(np.arctan2(rim[:, 1], rim[:, 0]))]
    a, b = rim, np.roll(rim, -1, axis=0)
    # Radial distance of the polygon along many directions d: solve t d = a + s (b - a).
    angles = np.linspace(0, 2 * math.pi, 7200, endpoint=False)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=-1)[:, None, :]
    e = (b - a)[None]
    det = d[..., 0] * -e[..., 1] + e[..., 0] * d[..., 1]
    t = (a[None, :, 0] * -e[..., 1] + e[..., 0] * a[None, :, 1]) / det
    s = (d[..., 0] * a[None, :, 1] - d[..., 1] * a[None, :, 0]) / det
    dist = np.where((s >= -1e-9) & (s <= 1 + 1e-9) & (t > 0), t, np.inf).min(axis=1)
    assert abs(dist.mean() - 1.0) < 1e-4
    h = math.pi / segments
    assert np.abs(dist - 1.0).max() < 1.2 * (1 - math.cos(h)) * 2


def test_flat_terrain_tiles_are_two_triangles() -> None:
    terrain = flat_terrain(half_extent_m=64.0, cell_m=1.0)  # 128 cells + edge ring -> 129 quads per side
    mesh = build_scene_mesh(TinyScene(terrain, ()), RenderConfig(terrain_tile_cells=32))
    tiles = math.ceil(129 / 32) ** 2
    assert mesh.triangle_count == 2 * tiles
    assert len(mesh.unit_first) == tiles
    assert np.all(mesh.instance_ids == TERRAIN_LOOKUP)
    lo, hi = mesh.bounds_ned
    np.testing.assert_allclose(lo[:2], [-64.0, -64.0])
    np.testing.assert_allclose(hi[:2], [64.0, 64.0])


def test_units_are_contiguous_and_cover_the_mesh() -> None:
    objects = tuple(single(k + 2, box(5.0 * k - 40.0, 3.0 * k, 1.0, 1.0, 2.0)) for k in range(20))
    mesh = build_scene_mesh(TinyScene(flat_terrain(), objects), RenderConfig(object_sort_tile_m=10.0))
    np.testing.assert_array_equal(mesh.unit_first[1:], mesh.unit_first[:-1] + mesh.unit_count[:-1])
    assert mesh.unit_first[0] == 0 and mesh.unit_first[-1] + mesh.unit_count[-1] == mesh.triangle_count
    # Every triangle corner lies inside its unit's bounding sphere; each object is one unit.
    unit = np.repeat(np.arange(len(mesh.unit_first)), mesh.unit_count)
    dist = np.linalg.norm(mesh.triangle_vertices_ned - mesh.unit_center_ned[unit][:, None, :], axis=-1)
    assert np.all(dist <= mesh.unit_radius_m[unit][:, None] + 1e-4)
    ids = mesh.triangle_ids
    objects_per_unit = [len(np.unique(ids[unit == u])) for u in np.unique(unit[ids != TERRAIN_LOOKUP])]
    assert objects_per_unit == [1] * len(objects)
    # Triangles share vertices, and each triangle's corners carry one id.
    assert len(mesh.vertices_ned) < 3 * mesh.triangle_count
    corner_ids = mesh.instance_ids[mesh.triangles]
    assert np.all(corner_ids == corner_ids[:, :1])


def test_cone_apex_and_terrain_surface_ids() -> None:
    cone = Primitive(PrimitiveKind.CONE, 3.0, 4.0, 2.0, 2.0, 2.0, 5.0, part_index=3)
    terrain = flat_terrain(cell_m=10.0, surface=1)
    mesh = build_scene_mesh(TinyScene(terrain, (single(7, cone),)), RenderConfig())
    pts = mesh.vertices_ned[mesh.instance_ids == encode_instance(7, 3)]
    assert pts[:, 2].min() == pytest.approx(-7.0)
    assert np.all(mesh.terrain.instance_ids == encode_instance(1, 1))


def test_bad_surface_index_is_refused() -> None:
    t = flat_terrain()
    bad = Terrain(
        t.origin_north_m,
        t.origin_east_m,
        t.cell_m,
        t.heights_up_m,
        np.full_like(t.surface, 16),
        t.colors_rgb,
        t.surface_names,
    )
    with pytest.raises(ValueError, match="surface"):
        build_scene_mesh(TinyScene(bad, ()), RenderConfig())


def test_skirt_must_cover_tolerance() -> None:
    with pytest.raises(ValueError, match="skirt"):
        RenderConfig(terrain_tolerance_m=0.1, terrain_skirt_m=0.05)


@pytest.mark.render
@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    roughness=st.sampled_from([0.0, 0.02, 0.3, 2.0]),
    tile=st.sampled_from([4, 8, 16]),
)
def test_simplified_terrain_is_within_tolerance_and_has_no_cracks(
    seed: int, roughness: float, tile: int
) -> None:
    import embreex.mesh_construction as em
    import embreex.rtcore_scene as es

    rng = np.random.default_rng(seed)
    n, cell = 40, 1.0
    coarse = rng.normal(0.0, roughness, (6, 6))
    idx = np.linspace(0, 5, n)
    i0 = np.clip(idx.astype(int), 0, 4)
    f = idx - i0
    rows = coarse[i0] * (1 - f)[:, None] + coarse[i0 + 1] * f[:, None]
    heights = rows[:, i0] * (1 - f)[None, :] + rows[:, i0 + 1] * f[None, :]
    heights += 0.5 * np.sin(np.arange(n) / 3.0)[None, :] * (roughness > 0)
    t = Terrain(
        0.0,
        0.0,
        cell,
        heights.astype(np.float32),
        np.zeros((n, n), np.uint8),
        np.zeros((n, n, 3), np.uint8),
        ("g",),
    )
    config = RenderConfig(terrain_tile_cells=tile)
    mesh = build_scene_mesh(TinyScene(t, ()), config)
    scene = es.EmbreeScene()
    em.TriangleMesh(scene, mesh.vertices_ned, mesh.triangles)

    def cast_down(north: np.ndarray, east: np.ndarray) -> np.ndarray:
        origins = np.stack([north, east, np.full_like(north, -100.0)], axis=-1).astype(np.float32)
        dirs = np.tile(np.array([0, 0, 1], np.float32), (len(north), 1))
        out = scene.run(origins, dirs, output=1)
        assert np.all(out["primID"] >= 0), "a downward ray fell through a crack"
        return 100.0 - out["tfar"]

    centres = (np.arange(n) + 0.5) * cell
    nn, ee = np.meshgrid(centres, centres, indexing="ij")
    up = cast_down(nn.ravel(), ee.ravel())
    assert np.abs(up - heights.ravel()).max() <= config.terrain_tolerance_m + 1e-3
    # Rays along tile borders (where steps change) and at random points.
    border = np.arange(0, n + 2, tile) * 1.0 - 0.5 * cell + 1e-3
    bn, be = np.meshgrid(border, rng.uniform(0.01, n - 0.01, 200), indexing="ij")
    cast_down(np.clip(bn.ravel(), 0.01, n - 0.01), be.ravel())
    cast_down(be.ravel(), np.clip(bn.ravel(), 0.01, n - 0.01))


def test_triangles_face_their_normals_and_skirts_are_two_sided() -> None:
    """Back-face culling (the moderngl backend) relies on this winding."""
    n = 64
    # Flat in the south half, bumpy in the north: tiles of different steps meet (skirts).
    bumps = np.sin(np.arange(n) / 2.0)
    ramp = np.where(np.arange(n)[:, None] < n // 2, 0.0, np.add.outer(bumps, bumps)).astype(np.float32)
    terrain = Terrain(
        -32.0, -32.0, 1.0, ramp, np.zeros((n, n), np.uint8), np.zeros((n, n, 3), np.uint8), ("g",)
    )
    parts = (
        box(3.0, 4.0, 1.0, 2.0, 3.0, yaw_deg=30.0),
        cylinder(-5.0, 2.0, 0.5, 4.0),
        Primitive(PrimitiveKind.CONE, 8.0, -6.0, 0.0, 2.0, 3.0, 4.0),
    )
    objects = tuple(single(k + 2, p) for k, p in enumerate(parts))
    mesh = build_scene_mesh(TinyScene(terrain, objects), RenderConfig(terrain_tile_cells=8))
    corners = mesh.triangle_vertices_ned.astype(np.float64)
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal = mesh.normals_ned[mesh.triangles].sum(axis=1)
    facing = np.einsum("ij,ij->i", face, normal)
    vertical = np.abs(face[:, 2]) < 1e-6 * np.linalg.norm(face, axis=1)
    skirt = vertical & (mesh.triangle_ids == TERRAIN_LOOKUP)
    assert skirt.any() and (mesh.triangle_ids != TERRAIN_LOOKUP).sum() > 0
    assert np.all(facing[~skirt] < 0.0)
    # Skirts cover their strips once in each winding: their face vectors cancel.
    np.testing.assert_allclose(face[skirt].sum(axis=0), 0.0, atol=1e-6)
    assert np.abs(face[skirt]).sum() > 1e-3


def test_frustum_culling_is_conservative() -> None:
    rng = np.random.default_rng(3)
    k = CameraIntrinsics.from_fov(80, 60, 90.0)
    pose = Pose(1.0, 2.0, -5.0, 33.0)
    for mount in DEFAULT_MOUNTS:
        tf = tf_camera_to_world(pose, mount)
        # Points on pixel rays at random ranges must be visible even with radius 0.
        rays = unit_rays(k).reshape(-1, 3) @ tf[:3, :3].T
        pick = rng.choice(len(rays), 300)
        pts = tf[:3, 3] + rays[pick] * rng.uniform(0.2, 99.0, (300, 1))
        assert frustum_visible(tf, k, 0.1, 100.0, pts, np.zeros(300)).all()
        # A point behind the camera is not, unless its sphere reaches forward.
        behind = tf[:3, 3] - 10.0 * tf[:3, 2]
        assert not frustum_visible(tf, k, 0.1, 100.0, behind[None], np.array([1.0]))[0]
        assert frustum_visible(tf, k, 0.1, 100.0, behind[None], np.array([10.5]))[0]


def test_frustum_culling_of_a_stack_of_views_is_each_views_answer() -> None:
    rng = np.random.default_rng(4)
    k = CameraIntrinsics.from_fov(64, 48, 80.0)
    tfs = np.stack([tf_camera_to_world(Pose(3.0, -1.0, -12.0, 71.0), m) for m in DEFAULT_MOUNTS])
    centres = rng.uniform(-60.0, 60.0, (500, 3))
    radii = rng.uniform(0.0, 8.0, 500)
    stacked = frustum_visible(tfs, k, 0.1, 50.0, centres, radii)
    assert stacked.shape == (len(DEFAULT_MOUNTS), 500)
    for tf, row in zip(tfs, stacked, strict=True):
        single = frustum_visible(tf, k, 0.1, 50.0, centres, radii)
        assert single.shape == (500,)
        np.testing.assert_array_equal(row, single)
        assert 0 < row.sum() < 500, "the sample must exercise both answers"


@given(st.lists(st.booleans(), min_size=1, max_size=40), st.integers(0, 30))
def test_draw_ranges_cover_exactly_the_visible_units_up_to_merged_gaps(visible: list[bool], gap: int) -> None:
    rng = np.random.default_rng(len(visible))
    count = rng.integers(1, 10, len(visible))
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    mask = np.array(visible)
    ranges = draw_ranges(mask, first, count, gap)
    drawn = np.zeros(int(count.sum()), bool)
    for start, n in ranges:
        assert not drawn[start : start + n].any()
        drawn[start : start + n] = True
    for u in range(len(visible)):
        unit = drawn[first[u] : first[u] + count[u]]
        if visible[u]:
            assert unit.all()
        else:
            assert unit.all() or not unit.any()
    hidden_drawn = sum(count[u] for u in range(len(visible)) if not visible[u] and drawn[first[u]])
    assert hidden_drawn <= gap * max(len(ranges), 1) + gap * len(visible)


def test_terrain_colours_nearest_and_bilinear() -> None:
    t = flat_terrain(half_extent_m=2.0, cell_m=1.0)  # 4 x 4 cells, centres at -1.5 .. 1.5
    colors = np.zeros((4, 4, 3), np.uint8)
    colors[:, 2:] = 255  # east half white
    t = Terrain(
        t.origin_north_m, t.origin_east_m, t.cell_m, t.heights_up_m, t.surface, colors, t.surface_names
    )
    lookup = build_scene_mesh(TinyScene(t, ()), RenderConfig()).terrain
    north = np.array([0.2, 0.2, 0.2, 0.2, 5.0])
    east = np.array([-0.5, 0.0, 0.49, 1.5, 9.0])
    np.testing.assert_allclose(lookup.colors_at(north, east, 1e9)[:, 0], [0, 0.5, 1, 1, 1])
    np.testing.assert_allclose(lookup.colors_at(north, east, 1.0)[:, 0], [0, 0.5, 0.99, 1, 1])
    east_near_border = np.array([-0.2, -0.1, 0.0, 0.1, 0.2])
    sharp = lookup.colors_at(np.zeros(5), east_near_border, 4.0)[:, 0]
    np.testing.assert_allclose(sharp, [0.0, 0.1, 0.5, 0.9, 1.0])
