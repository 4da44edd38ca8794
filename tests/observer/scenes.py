"""Small analytic test scenes for the observer: flat grass and axis-aligned single-box objects.

Objects are rendered with companion.testing's exact ray caster, whose instance ids (16 * (k + 2) for
box k) match the scene convention when object k has object_id k + 2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.testing import Box, render_frame
from companion.types import CameraFrame, Pose, SizeClass, TargetSpec
from sim.observer import ObserverProfile, SimulatedObserver, load_profile
from sim.world.catalogue import CategorySpec
from sim.world.scene import ObjectKind, Primitive, PrimitiveKind, Scene, SceneObject, Terrain

# The test catalogue uses the real contract type.
Category = CategorySpec


def _category(key: str, name: str, size: SizeClass, **kw: tuple[str, ...]) -> Category:
    return Category(
        key=key,
        name=name,
        size_class=size,
        parts=kw.get("parts", ("body",)),
        discriminative_attributes=kw.get("attributes", (f"{key} shape",)),
        verification_cues=kw.get("cues", (f"{key} outline",)),
        appearance_by_range={"near": f"a {key}", "mid": f"a small {key}", "far": "a speck"},
        supportive_contexts=kw.get("supportive", ()),
        suppressive_contexts=kw.get("suppressive", ()),
        confusers=kw.get("confusers", ()),
    )


CATALOGUE: dict[str, Category] = {
    c.key: c
    for c in (
        _category(
            "fire_hydrant",
            "FireHydrant",
            SizeClass.SMALL,
            parts=("body", "cap", "nozzle"),
            attributes=("red paint", "squat cast-iron body"),
            cues=("red body", "side nozzles", "domed cap"),
            supportive=("sidewalk", "bench", "city_street"),
            suppressive=("water",),
            confusers=("mailbox", "bollard"),
        ),
        _category("mailbox", "Mailbox", SizeClass.SMALL, confusers=("fire_hydrant",)),
        _category("bollard", "Bollard", SizeClass.SMALL),
        _category("bench", "Bench", SizeClass.SMALL, supportive=("park",)),
        _category(
            "grain_silo",
            "GrainSilo",
            SizeClass.BIG,
            cues=("cylindrical tower", "domed roof"),
            supportive=("farm", "field"),
            confusers=("water_tower",),
        ),
        _category("water_tower", "WaterTower", SizeClass.BIG),
        _category("car", "Car", SizeClass.MID, cues=("four wheels", "windows"), supportive=("road",)),
    )
}


@dataclass(frozen=True)
class BoxSpec:
    """One single-box object: category, horizontal centre, sizes (north, east, height), base height."""

    category: str
    north_m: float
    east_m: float
    size_n_m: float
    size_e_m: float
    height_m: float
    base_up_m: float = 0.0


def flat_terrain(surface_names: tuple[str, ...]) -> Terrain:
    n = 40
    return Terrain(
        origin_north_m=-200.0,
        origin_east_m=-200.0,
        cell_m=10.0,
        heights_up_m=np.zeros((n, n), dtype=np.float32),
        surface=np.zeros((n, n), dtype=np.uint8),
        colors_rgb=np.full((n, n, 3), 90, dtype=np.uint8),
        surface_names=surface_names,
    )


def make_scene(
    boxes: Sequence[BoxSpec], kind: str = "park", surface_names: tuple[str, ...] = ("grass",)
) -> Scene:
    """A scene on flat terrain whose object k (object_id k + 2) is ``boxes[k]``."""
    objects = tuple(
        SceneObject(
            object_id=k + 2,
            category=b.category,
            kind=ObjectKind(b.category) if b.category in ("building", "tree") else ObjectKind.CATALOGUE,
            primitives=(
                Primitive(
                    PrimitiveKind.BOX, b.north_m, b.east_m, b.base_up_m, b.size_n_m, b.size_e_m, b.height_m
                ),
            ),
            attributes={"color": "red", "material": "metal"},
        )
        for k, b in enumerate(boxes)
    )
    return Scene(
        seed=0,
        family="open",
        kind=kind,
        half_extent_m=200.0,
        terrain=flat_terrain(surface_names),
        objects=objects,
    )


def as_boxes(scene: Scene) -> list[Box]:
    out = []
    for obj in scene.objects:
        (p,) = obj.primitives
        out.append(
            Box(p.north_m, p.east_m, p.size_x_m / 2, p.size_y_m / 2, p.base_up_m, p.base_up_m + p.height_m)
        )
    return out


def render(
    scene: Scene, pose: Pose, view: str = "front", size: int = 128, timestamp_us: int = 0
) -> CameraFrame:
    return render_frame(pose, view, as_boxes(scene), size=size, timestamp_us=timestamp_us)


def object_image(frame: CameraFrame) -> npt.NDArray[np.int64]:
    """Per-pixel object id of a frame (0 sky, 1 terrain)."""
    assert frame.instance_id is not None
    return frame.instance_id.astype(np.int64) // 16


def target_spec(category: str) -> TargetSpec:
    c = CATALOGUE[category]
    return TargetSpec(name=c.name, size_class=c.size_class, description=f"a red {c.key}")


def profile(name: str = "vlm-default", **sections: dict[str, object]) -> ObserverProfile:
    """A shipped profile with some sections' fields replaced (validated again)."""
    base = load_profile(name).model_dump()
    for section, fields in sections.items():
        base[section] = {**base[section], **fields}
    return ObserverProfile.model_validate(base)


def make_observer(
    scene, target_id: int, prof: ObserverProfile | str = "vlm-default", seed: int = 0
) -> SimulatedObserver:
    category = next(o.category for o in scene.objects if o.object_id == target_id)
    p = load_profile(prof) if isinstance(prof, str) else prof
    return SimulatedObserver(scene, target_id, target_spec(category), p, seed, catalogue=CATALOGUE)


def replays(frame: CameraFrame, n: int) -> Iterator[CameraFrame]:
    """The same view at ``n`` different timestamps (independent draws of the observer)."""
    for i in range(n):
        yield dataclasses.replace(frame, timestamp_us=1_000_000 + 200_000 * i)


def assert_rate(hits: int, n: int, p: float, sigmas: float = 4.5) -> None:
    """``hits`` out of ``n`` is consistent with probability ``p`` (exactly zero / all when p is 0 / 1)."""
    assert n > 0
    if p in (0.0, 1.0):
        assert hits == p * n, f"{hits}/{n} for p={p}"
        return
    tol = sigmas * math.sqrt(p * (1.0 - p) / n)
    assert abs(hits / n - p) <= tol, f"rate {hits}/{n}={hits / n:.3f}, expected {p:.3f} +/- {tol:.3f}"
