"""Procedural scenes: determinism, every kind, layout per family, objects on the ground and in context."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from sim.world.catalogue import CATEGORIES, footprint_dims_m
from sim.world.config import GeneratorConfig
from sim.world.generator import SCENE_KINDS, generate_scene
from sim.world.scene import FIRST_OBJECT_ID, PARTS_PER_OBJECT, SURFACE_NAMES, ObjectKind, Scene

KINDS = sorted(SCENE_KINDS)
SEEDS = (0, 1)


@cache
def scene(seed: int, kind: str) -> Scene:
    return generate_scene(seed, kind)


def test_same_seed_same_scene() -> None:
    assert generate_scene(42, "city_street") == generate_scene(42, "city_street")
    assert generate_scene(42) == generate_scene(42)
    assert generate_scene(42, "city_street") != generate_scene(43, "city_street")
    assert generate_scene(42).kind in SCENE_KINDS


def test_unknown_kind_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown scene kind"):
        generate_scene(0, "moon_base")


def test_both_families_are_present() -> None:
    assert set(SCENE_KINDS.values()) == {"open", "cluttered"}
    assert {k for k, f in SCENE_KINDS.items() if f == "open"} == {"farm", "park", "suburb", "winter_town"}


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_generates_a_valid_scene(kind: str) -> None:
    for seed in SEEDS:
        s = scene(seed, kind)
        assert (s.kind, s.family, s.seed) == (kind, SCENE_KINDS[kind], seed)
        t = s.terrain
        assert t.surface_names == SURFACE_NAMES
        assert int(t.surface.max()) < len(SURFACE_NAMES)
        assert t.heights_up_m.shape == t.surface.shape == t.colors_rgb.shape[:2]
        assert (
            t.origin_north_m <= -s.half_extent_m
            and t.origin_north_m + t.cell_m * t.surface.shape[0] >= s.half_extent_m
        )
        assert 1.0 <= t.cell_m <= 2.0
        prims = sum(len(o.primitives) for o in s.objects)
        assert 300 <= prims <= 1500, prims
        assert [o.object_id for o in s.objects] == list(
            range(FIRST_OBJECT_ID, FIRST_OBJECT_ID + len(s.objects))
        )
        assert all(0 <= p.part_index < PARTS_PER_OBJECT for o in s.objects for p in o.primitives)
        classes = {CATEGORIES[o.category].size_class for o in s.objects if o.kind is ObjectKind.CATALOGUE}
        assert len(classes) == 3
        for o in s.objects:
            for p in o.primitives:
                assert max(abs(p.north_m), abs(p.east_m)) <= s.half_extent_m
            if o.kind is ObjectKind.TREE:
                assert [p.part for p in o.primitives] == ["trunk", "crown"]


@pytest.mark.parametrize("kind", KINDS)
def test_objects_stand_on_the_terrain(kind: str) -> None:
    s = scene(0, kind)
    for o in s.objects:
        base = min(p.base_up_m for p in o.primitives)
        lowest = [p for p in o.primitives if p.base_up_m == base]
        ground = s.ground_up_m(np.array([p.north_m for p in lowest]), np.array([p.east_m for p in lowest]))
        # Based at the lowest ground under the footprint (sampled at the terrain resolution): never floating
        # by more than a centimetre, buried at most by the local slope.
        assert np.all(base <= ground + 0.01), o.category
        size = max(max(p.size_x_m, p.size_y_m) for p in o.primitives)
        assert np.all(ground - base <= 0.5 + 0.6 * size), o.category


def _in_context(s: Scene, obj_index: int) -> bool:
    cfg = GeneratorConfig()
    o = s.objects[obj_index]
    spec = CATEGORIES[o.category]
    n = float(np.mean([p.north_m for p in o.primitives]))
    e = float(np.mean([p.east_m for p in o.primitives]))
    t = s.terrain
    i = int((n - t.origin_north_m) // t.cell_m)
    j = int((e - t.origin_east_m) // t.cell_m)
    if t.surface_names[int(t.surface[i, j])] in spec.supportive_contexts:
        return True
    reach = cfg.near_distance_m + 0.5 * math.hypot(*footprint_dims_m(o)) + 2 * t.cell_m
    for other in s.objects:
        if other is o or other.category not in spec.supportive_contexts:
            continue
        for p in other.primitives:
            half = 0.5 * math.hypot(p.size_x_m, p.size_y_m)
            if math.hypot(p.north_m - n, p.east_m - e) <= reach + half:
                return True
    return False


def test_catalogue_objects_are_mostly_in_supportive_contexts() -> None:
    placed = supported = 0
    for kind in KINDS:
        s = scene(0, kind)
        for k, o in enumerate(s.objects):
            if o.kind is ObjectKind.CATALOGUE:
                placed += 1
                supported += _in_context(s, k)
    share = supported / placed
    assert 0.75 <= share < 1.0, share


@pytest.mark.parametrize("kind", KINDS)
def test_scenes_hold_confusers_of_their_categories(kind: str) -> None:
    s = scene(1, kind)
    present = {o.category for o in s.objects if o.kind is ObjectKind.CATALOGUE}
    pairs = {(c, x) for c in present for x in CATEGORIES[c].confusers if x in present}
    assert len(pairs) >= 3


def test_cluttered_is_denser_and_taller_than_open() -> None:
    def stats(family: str) -> tuple[float, float]:
        counts, heights = [], []
        for kind in (k for k, f in SCENE_KINDS.items() if f == family):
            for seed in SEEDS:
                walls = [o.primitives[0] for o in scene(seed, kind).objects if o.kind is ObjectKind.BUILDING]
                counts.append(len(walls))
                heights += [w.height_m for w in walls]
        return float(np.mean(counts)), float(np.mean(heights))

    open_count, open_height = stats("open")
    dense_count, dense_height = stats("cluttered")
    assert dense_count > 1.5 * open_count
    assert dense_height > 1.3 * open_height


def test_scene_kinds_shape_the_catalogue() -> None:
    farm = {o.category for seed in SEEDS for o in scene(seed, "farm").objects}
    downtown = {o.category for seed in SEEDS for o in scene(seed, "downtown").objects}
    winter = {o.category for seed in SEEDS for o in scene(seed, "winter_town").objects}
    assert {"tractor", "hay_bale", "barn", "grain_silo", "cow", "sheep"} & farm
    assert not {"snowman", "sled"} & (farm | downtown)
    assert {"snowman", "sled"} & winter
    assert {"car", "bus", "traffic_light", "bench", "fire_hydrant"} & downtown
