"""The observer on frames of the project renderer: multi-part, yawed and round objects, occlusion."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
import pytest

from companion.types import MatchType, Pose, TargetSpec
from sim.observer import SimulatedObserver, load_profile
from sim.world.scene import ObjectKind, Primitive, PrimitiveKind, Scene, SceneObject

if TYPE_CHECKING:
    from sim.render import Renderer

from .scenes import CATALOGUE, flat_terrain, make_observer, object_image, profile, target_spec

P = Primitive
HYDRANT = SceneObject(
    2,
    "fire_hydrant",
    ObjectKind.CATALOGUE,
    (
        P(PrimitiveKind.CYLINDER, 10.0, 2.0, 0.0, 0.5, 0.5, 0.8, part="body", part_index=0),
        P(PrimitiveKind.CONE, 10.0, 2.0, 0.8, 0.5, 0.5, 0.3, part="cap", part_index=1),
        P(PrimitiveKind.BOX, 10.0, 2.0, 0.4, 0.2, 0.8, 0.15, yaw_deg=30.0, part="nozzle", part_index=2),
    ),
)
MAILBOX = SceneObject(
    3, "mailbox", ObjectKind.CATALOGUE, (P(PrimitiveKind.BOX, 6.0, -4.0, 0.0, 0.5, 0.4, 1.2, 25.0),)
)
CAR = SceneObject(
    4, "car", ObjectKind.CATALOGUE, (P(PrimitiveKind.BOX, 45.0, 10.0, 0.0, 4.5, 1.8, 1.5, 40.0),)
)
BUILDING = SceneObject(
    5, "building", ObjectKind.BUILDING, (P(PrimitiveKind.BOX, 30.0, 10.0, 0.0, 10.0, 10.0, 12.0),)
)
TREE = SceneObject(
    6,
    "tree",
    ObjectKind.TREE,
    (
        P(PrimitiveKind.CYLINDER, -8.0, 12.0, 0.0, 0.4, 0.4, 3.0, part="trunk", part_index=0),
        P(PrimitiveKind.CONE, -8.0, 12.0, 3.0, 3.0, 3.0, 5.0, part="crown", part_index=1),
    ),
)
SCENE = Scene(0, "open", "park", 100.0, flat_terrain(("grass",)), (HYDRANT, MAILBOX, CAR, BUILDING, TREE))


@pytest.fixture(scope="module")
def renderer() -> Iterator[Renderer]:
    render = pytest.importorskip("sim.render")
    r = render.make_renderer(SCENE, backend="embree", rgb_size=None, depth_size=(128, 128))
    yield r
    r.close()


@pytest.mark.render
def test_visible_fraction_on_rendered_frames(renderer: Renderer) -> None:
    obs = make_observer(SCENE, 2, "oracle")
    front = renderer.render(Pose(0.0, 10.0, -2.0, 0.0))["front"]
    # The car stands right behind the building: no pixels, nothing facing the camera is unoccluded.
    assert not (object_image(front) == 4).any()
    assert obs.visible_fraction(front, 4) == 0.0
    assert obs.visible_fraction(front, 5) >= 0.9
    side = renderer.render(Pose(0.0, 0.0, -2.0, 11.0))["front"]
    assert obs.visible_fraction(side, 2) >= 0.85
    o = obs.observe_sync(side, obs.target, obs.cue)
    assert o.match is MatchType.EXACT and o.stop_ready


@pytest.mark.render
def test_rendered_views_report_only_visible_objects(renderer: Renderer) -> None:
    prof = profile(hallucination={"probability": 0.0}, confusers={"strong_probability": 0.6})
    obs = make_observer(SCENE, 2, prof, seed=4)
    rng = np.random.default_rng(1)
    claims = 0
    for _ in range(6):
        pose = Pose(
            rng.uniform(-15, 15), rng.uniform(-15, 15), -rng.uniform(1.0, 20.0), rng.uniform(-180, 180)
        )
        for frame in renderer.render(pose).frames.values():
            objects = object_image(frame)
            visible = {SCENE.object(int(i)).category for i in np.unique(objects) if i >= 2}
            for _ in range(5):
                o = obs.observe_sync(frame, obs.target, obs.cue)
                assert set(o.visible_objects) <= visible - {"fire_hydrant"}
                if o.match.is_target_specific:
                    assert o.target_point_uv is not None
                    claims += 1
                    col, row = int(o.target_point_uv[0] * 128), int(o.target_point_uv[1] * 128)
                    window = objects[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3]
                    assert np.isin(window, [2, 3]).any()
    assert claims > 0


@pytest.mark.render
def test_observe_sync_is_fast(renderer: Renderer) -> None:
    """Budget: ~0.3 ms per view with nothing relevant in view, ~1 ms with the target (x3 slack here)."""
    obs: SimulatedObserver = SimulatedObserver(
        SCENE, 2, target_spec("fire_hydrant"), profile(), 0, catalogue=CATALOGUE
    )
    big = pytest.importorskip("sim.render").make_renderer(SCENE, backend="embree", rgb_size=None)
    try:
        views = big.render(Pose(0.0, 0.0, -2.0, 11.0))
    finally:
        big.close()

    def median_ms(name: str) -> float:
        frame = views[name]
        times = []
        for _ in range(300):
            t0 = time.perf_counter()
            obs.observe_sync(frame, obs.target, obs.cue)
            times.append(time.perf_counter() - t0)
        return 1e3 * float(np.median(times))

    assert (object_image(views["front"]) == 2).any()
    assert not (object_image(views["left"]) == 2).any()
    assert median_ms("left") <= 0.9
    assert median_ms("front") <= 3.0


@pytest.mark.render
def test_catalogue_objects_with_the_default_catalogue() -> None:
    catalogue = pytest.importorskip("sim.world.catalogue")
    render = pytest.importorskip("sim.render")
    rng = np.random.default_rng(2)

    def place(key: str, object_id: int, north_m: float, east_m: float) -> SceneObject:
        return catalogue.build_object(
            catalogue.draw_instance(key, rng), object_id, north_m, east_m, 0.0, 30.0
        )

    hydrant = place("fire_hydrant", 2, 8.0, 1.0)
    scene = Scene(
        0,
        "cluttered",
        "city_street",
        100.0,
        flat_terrain(("sidewalk",)),
        (hydrant, place("bollard", 3, 6.0, -2.0), place("bench", 4, 9.0, 4.0)),
    )
    spec = catalogue.CATEGORIES["fire_hydrant"]
    target = TargetSpec(spec.name, spec.size_class, catalogue.describe(hydrant))
    oracle = SimulatedObserver(scene, 2, target, load_profile("oracle"), 0)
    default = SimulatedObserver(scene, 2, target, load_profile("vlm-default"), 0)
    r = render.make_renderer(scene, backend="embree", rgb_size=None, depth_size=(128, 128))
    try:
        frame = r.render(Pose(0.0, 0.0, -2.0, 5.0))["front"]
    finally:
        r.close()
    o = oracle.observe_sync(frame, target, oracle.cue)
    assert o.match is MatchType.EXACT and o.verification_cues_met == spec.verification_cues
    assert o.scene_categories[:2] == ("city_street", "sidewalk")
    assert set(o.visible_objects) <= {"bollard", "bench"}
    for _ in range(50):
        d = default.observe_sync(frame, target, default.cue)
        assert set(d.visible_objects) <= {"bollard", "bench"}
        assert set(d.verification_cues_met) <= set(spec.verification_cues)
