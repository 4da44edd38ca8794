"""The target cue is catalogue knowledge only; construction and input errors are clear."""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np
import pytest

from companion.perception.base import PerceptionBackend
from companion.testing import render_viewset
from companion.types import MatchType, Pose, SizeClass, TargetCue, TargetSpec
from sim.observer import SimulatedObserver, load_profile
from sim.observer.knowledge import build_cue
from sim.observer.visibility import bounding_extent

from .scenes import CATALOGUE, BoxSpec, as_boxes, make_observer, make_scene, render, target_spec


def _cue_for_target_at(north_m: float, east_m: float, seed: int) -> TargetCue:
    scene = make_scene(
        [BoxSpec("mailbox", 5.0, 5.0, 0.6, 0.6, 1.3), BoxSpec("fire_hydrant", north_m, east_m, 1, 1, 1)]
    )
    obs = make_observer(scene, 3, seed=seed)
    views = render_viewset(Pose(0.0, 0.0, -3.0, 0.0), size=32)
    return asyncio.run(obs.target_cue(target_spec("fire_hydrant"), views))


def test_cue_is_the_category_knowledge() -> None:
    cue = _cue_for_target_at(10.0, 0.0, seed=1)
    spec = CATALOGUE["fire_hydrant"]
    assert cue.target_name == "FireHydrant"
    assert cue.discriminative_attributes == spec.discriminative_attributes
    assert cue.parts == spec.parts
    assert cue.appearance_by_range == spec.appearance_by_range
    assert cue.supportive_contexts == spec.supportive_contexts
    assert cue.suppressive_contexts == spec.suppressive_contexts
    assert cue.confusers == spec.confusers
    assert cue.verification_cues == spec.verification_cues


def test_cue_says_nothing_about_where_the_target_is() -> None:
    cues = [_cue_for_target_at(n, e, s) for n, e, s in ((10.0, 0.0, 1), (-40.0, 33.0, 2), (3.0, -70.0, 3))]
    assert cues[0] == cues[1] == cues[2]


def test_real_catalogue_cues() -> None:
    catalogue = pytest.importorskip("sim.world.catalogue")
    assert len(catalogue.CATEGORIES) >= 60
    for key, spec in catalogue.CATEGORIES.items():
        cue = build_cue(spec, TargetSpec(spec.name, spec.size_class, "described"))
        assert cue.verification_cues == tuple(spec.verification_cues), key
        assert cue.confusers == tuple(spec.confusers), key
        assert set(cue.appearance_by_range) == {"near", "mid", "far"}, key


def test_size_prior_is_the_catalogue_median() -> None:
    """The band prior is what the world's objects are like (not a number chosen for any method)."""
    catalogue = pytest.importorskip("sim.world.catalogue")
    rng = np.random.default_rng(0)
    diameters: dict[SizeClass, list[float]] = {c: [] for c in SizeClass}
    for key, spec in catalogue.CATEGORIES.items():
        for _ in range(20):
            obj = catalogue.build_object(
                catalogue.draw_instance(key, rng), 2, 0.0, 0.0, 0.0, float(rng.uniform(0, 360))
            )
            diameters[spec.size_class].append(2.0 * bounding_extent(obj).radius_m)
    prior = load_profile("vlm-default").band.typical_diameter_m
    for size_class, values in diameters.items():
        assert prior.of(size_class) == pytest.approx(float(np.median(values)), rel=0.15), size_class


def test_target_name_must_name_the_target_category() -> None:
    scene = make_scene([BoxSpec("fire_hydrant", 10.0, 0.0, 1.0, 1.0, 1.0)])
    prof = load_profile("vlm-default")
    wrong = TargetSpec("Mailbox", SizeClass.SMALL, "a mailbox")
    with pytest.raises(ValueError, match="does not name the target object's category"):
        SimulatedObserver(scene, 2, wrong, prof, 0, catalogue=CATALOGUE)
    keyed = TargetSpec("fire hydrant", SizeClass.SMALL, "a hydrant")
    SimulatedObserver(scene, 2, keyed, prof, 0, catalogue=CATALOGUE)
    with pytest.raises(ValueError, match="not an object of the scene"):
        SimulatedObserver(scene, 9, target_spec("fire_hydrant"), prof, 0, catalogue=CATALOGUE)


def test_observe_rejects_another_target_and_frames_without_ids() -> None:
    scene = make_scene([BoxSpec("fire_hydrant", 10.0, 0.0, 1.0, 1.0, 1.0)])
    obs = make_observer(scene, 2)
    frame = render(scene, Pose(0.0, 0.0, -1.0, 0.0))
    with pytest.raises(ValueError, match="built for target"):
        obs.observe_sync(frame, target_spec("mailbox"), None)
    with pytest.raises(ValueError, match="no instance ids"):
        obs.observe_sync(dataclasses.replace(frame, instance_id=None), target_spec("fire_hydrant"), None)
    foreign = frame.instance_id.copy()  # type: ignore[union-attr]
    foreign[0, 0] = 16 * 40
    with pytest.raises(ValueError, match="not in the scene"):
        obs.observe_sync(dataclasses.replace(frame, instance_id=foreign), target_spec("fire_hydrant"), None)


def test_is_a_perception_backend() -> None:
    scene = make_scene([BoxSpec("fire_hydrant", 10.0, 0.0, 1.0, 1.0, 1.0)])
    backend: PerceptionBackend = make_observer(scene, 2, "oracle")
    target = target_spec("fire_hydrant")
    views = render_viewset(Pose(0.0, 0.0, -0.5, 0.0), as_boxes(scene), size=64)
    cue = asyncio.run(backend.target_cue(target, views))
    o = asyncio.run(backend.observe(views["front"], target, cue))
    assert o.view == "front" and o.match is MatchType.EXACT and o.stop_ready
