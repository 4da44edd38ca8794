"""The target catalogue: coverage of the size classes, knowledge consistency, geometry, descriptions."""

from __future__ import annotations

import re
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.types import SizeClass
from sim.world.catalogue import (
    CATEGORIES,
    COLOR_RGB,
    DESIGNS,
    build_object,
    context_vocabulary,
    describe,
    draw_instance,
    footprint_dims_m,
    footprint_m2,
)
from sim.world.config import CatalogueConfig
from sim.world.scene import PARTS_PER_OBJECT, SURFACE_NAMES, ObjectKind

KEYS = sorted(CATEGORIES)


def test_catalogue_size_and_class_shares() -> None:
    assert len(CATEGORIES) >= 60
    counts = Counter(spec.size_class for spec in CATEGORIES.values())
    assert set(counts) == set(SizeClass)
    share = {c: n / len(CATEGORIES) for c, n in counts.items()}
    # UAV-ON: small 60 %, mid 23 %, big 18 %.
    assert share[SizeClass.SMALL] == pytest.approx(0.60, abs=0.05)
    assert share[SizeClass.MID] == pytest.approx(0.23, abs=0.05)
    assert share[SizeClass.BIG] == pytest.approx(0.18, abs=0.05)


def test_knowledge_is_consistent() -> None:
    vocabulary = context_vocabulary()
    names = [spec.name for spec in CATEGORIES.values()]
    assert len(set(names)) == len(names)
    for key, spec in CATEGORIES.items():
        assert spec.key == key and re.fullmatch(r"[a-z_]+", key)
        assert spec.confusers and all(c in CATEGORIES and c != key for c in spec.confusers)
        assert set(spec.supportive_contexts) <= vocabulary, key
        assert set(spec.suppressive_contexts) <= vocabulary, key
        assert not set(spec.supportive_contexts) & set(spec.suppressive_contexts), key
        assert any(c in SURFACE_NAMES for c in spec.supportive_contexts), f"{key}: no supportive surface"
        assert set(spec.appearance_by_range) == {"near", "mid", "far"}
        assert spec.verification_cues and spec.discriminative_attributes
        assert 2 <= len(spec.parts) <= PARTS_PER_OBJECT, key


def test_colour_roles_resolve() -> None:
    for key, design in DESIGNS.items():
        assert "color" in design.attributes and "material" in design.attributes, key
        for shape in design.shapes:
            words = design.attributes.get(shape.color, (shape.color,))
            assert all(w in COLOR_RGB for w in words), (key, shape.color)


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(KEYS), seed=st.integers(0, 2**32 - 1), yaw=st.floats(-180.0, 180.0))
def test_instances_match_their_size_class(key: str, seed: int, yaw: float) -> None:
    bounds = CatalogueConfig()
    instance = draw_instance(key, np.random.default_rng(seed))
    obj = build_object(instance, 2, 10.0, -5.0, 1.5, yaw)
    area = footprint_m2(obj)
    expected = CATEGORIES[key].size_class
    if expected is SizeClass.SMALL:
        assert area <= bounds.small_max_footprint_m2
    elif expected is SizeClass.MID:
        assert bounds.small_max_footprint_m2 < area <= bounds.mid_max_footprint_m2
    else:
        assert area > bounds.mid_max_footprint_m2
    # The footprint is measured in the object's own frame: independent of the heading.
    upright = build_object(instance, 2, 10.0, -5.0, 1.5, 0.0)
    assert footprint_dims_m(obj) == pytest.approx(footprint_dims_m(upright), abs=1e-9)
    assert min(p.base_up_m for p in obj.primitives) == pytest.approx(1.5)
    assert obj.kind is ObjectKind.CATALOGUE and obj.category == key
    parts = CATEGORIES[key].parts
    assert all(parts[p.part_index] == p.part for p in obj.primitives)


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(KEYS), seed=st.integers(0, 2**32 - 1))
def test_description_names_colour_and_category(key: str, seed: int) -> None:
    instance = draw_instance(key, np.random.default_rng(seed))
    text = describe(build_object(instance, 2, 0.0, 0.0, 0.0, 0.0))
    assert instance.attributes["color"] in text
    assert key.replace("_", " ") in text
    assert "{" not in text and "  " not in text


def test_footprint_of_a_known_object() -> None:
    instance = draw_instance("shipping_container", np.random.default_rng(0))
    obj = build_object(instance, 2, 0.0, 0.0, 0.0, 30.0)
    length, width = footprint_dims_m(obj)
    assert length == pytest.approx(instance.length_m, abs=1e-9)
    assert width == pytest.approx(instance.width_m, abs=1e-9)
    assert footprint_m2(obj) == pytest.approx(instance.length_m * instance.width_m)


def test_example_descriptions_read_like_uav_on() -> None:
    rng = np.random.default_rng(3)
    texts = {describe(build_object(draw_instance("monkey_bars", rng), 2, 0, 0, 0, 0)) for _ in range(5)}
    assert all("poles connected by horizontal" in t and "climbing in playgrounds" in t for t in texts)
    car = describe(build_object(draw_instance("car", rng), 2, 0, 0, 0, 0))
    assert re.fullmatch(r"[a-z]+ [a-z]+ [a-z ]+ (two|four)-door car with .+", car)
