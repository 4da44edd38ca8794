"""Scene format: equality including arrays, save/load round trip, deterministic bytes, ground height."""

from __future__ import annotations

import dataclasses
import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from sim.world.generator import generate_scene
from sim.world.scene import Scene, Terrain
from tests.world.scenes import box, scene_with, terrain


def test_round_trip_is_identical(tmp_path: Path) -> None:
    scene = generate_scene(7, "old_town")
    path = tmp_path / "scene.json.gz"
    scene.save(path)
    loaded = Scene.load(path)
    assert loaded == scene
    assert loaded.terrain.heights_up_m.dtype == scene.terrain.heights_up_m.dtype
    assert loaded.objects[5].primitives == scene.objects[5].primitives
    again = tmp_path / "again.json.gz"
    loaded.save(again)
    assert again.read_bytes() == path.read_bytes()


def test_same_seed_same_bytes_other_seed_differs(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.gz", tmp_path / "b.gz", tmp_path / "c.gz"
    generate_scene(3, "farm").save(a)
    generate_scene(3, "farm").save(b)
    generate_scene(4, "farm").save(c)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()


def test_equality_sees_array_and_object_changes() -> None:
    scene = scene_with(box(0.0, 0.0, 1.0, 1.0, 1.0))
    heights = scene.terrain.heights_up_m.copy()
    heights[3, 4] += 0.25
    assert (
        dataclasses.replace(scene, terrain=dataclasses.replace(scene.terrain, heights_up_m=heights)) != scene
    )
    recast = dataclasses.replace(scene.terrain, heights_up_m=scene.terrain.heights_up_m.astype(np.float64))
    assert dataclasses.replace(scene, terrain=recast) != scene
    assert dataclasses.replace(scene, objects=()) != scene
    assert scene_with(box(0.0, 0.0, 1.0, 1.0, 1.0)) == scene


def test_load_rejects_other_versions(tmp_path: Path) -> None:
    path = tmp_path / "old.gz"
    scene_with().save(path)
    data = json.loads(gzip.decompress(path.read_bytes()))
    data["format_version"] = 0
    path.write_bytes(gzip.compress(json.dumps(data).encode()))
    with pytest.raises(ValueError, match="format version"):
        Scene.load(path)


def test_ground_is_bilinear_between_cell_centres() -> None:
    t = terrain(half_m=10.0, cell_m=1.0, slope_north=0.3, up_m=1.0)
    heights = np.asarray(t.heights_up_m).copy()
    heights[10, 10] += 2.0  # a bump at the cell centred on (0.5, 0.5)
    scene = Scene(0, "open", "park", 10.0, _with_heights(t, heights), ())
    assert float(scene.ground_up_m(0.5, 0.5)) == pytest.approx(heights[10, 10])
    assert float(scene.ground_up_m(1.0, 0.5)) == pytest.approx(0.5 * (heights[10, 10] + heights[11, 10]))
    assert float(scene.ground_up_m(1.0, 1.0)) == pytest.approx(heights[10:12, 10:12].mean())
    # Vectorised, and clamped to the edge cells outside the terrain.
    grid = scene.ground_up_m(np.zeros((2, 3)), np.zeros((2, 3)))
    assert grid.shape == (2, 3)
    assert float(scene.ground_up_m(50.0, 0.0)) == pytest.approx(heights[-1, 10])


def _with_heights(t: Terrain, heights: np.ndarray) -> Terrain:
    return dataclasses.replace(t, heights_up_m=heights.astype(np.float32))


def test_object_lookup() -> None:
    scene = generate_scene(1, "park")
    some = scene.objects[10]
    assert scene.object(some.object_id) is some
    shuffled = dataclasses.replace(scene, objects=tuple(reversed(scene.objects)))
    assert shuffled.object(some.object_id) is some
    with pytest.raises(KeyError):
        scene.object(1)


def test_ground_at_one_point_is_the_vectorised_ground_bit_for_bit() -> None:
    scene = generate_scene(3, None)
    t = scene.terrain
    rng = np.random.default_rng(3)
    reach_m = 1.3 * scene.half_extent_m  # outside the terrain too, where the edge cells are clamped
    points = [tuple(p) for p in rng.uniform(-reach_m, reach_m, (5000, 2))]
    # Cell centres and borders, where the interpolation weights are exactly 0, 1/2 or 1.
    points += [
        (t.origin_north_m + 0.5 * i * t.cell_m, t.origin_east_m + 0.5 * j * t.cell_m)
        for i in range(-2, 6)
        for j in range(-2, 6)
    ]
    for north_m, east_m in points:
        assert scene.ground_up_at(north_m, east_m) == float(scene.ground_up_m(north_m, east_m))
