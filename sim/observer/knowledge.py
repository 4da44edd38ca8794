"""What the simulated observer knows without looking: category knowledge and the scene's object definitions.

The observer codes against two small protocols so that it depends only on the fields the
scene/catalogue contract names (sim.world.scene.Scene and sim.world.catalogue.CategorySpec satisfy
them structurally).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Protocol

from companion.types import SizeClass, TargetCue, TargetSpec
from sim.world.scene import SceneObject, Terrain


class CategoryLike(Protocol):
    """The catalogue knowledge of one category (sim.world.catalogue.CategorySpec)."""

    @property
    def key(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def size_class(self) -> SizeClass: ...
    @property
    def parts(self) -> tuple[str, ...]: ...
    @property
    def discriminative_attributes(self) -> tuple[str, ...]: ...
    @property
    def verification_cues(self) -> tuple[str, ...]: ...
    @property
    def appearance_by_range(self) -> dict[str, str]: ...
    @property
    def supportive_contexts(self) -> tuple[str, ...]: ...
    @property
    def suppressive_contexts(self) -> tuple[str, ...]: ...
    @property
    def confusers(self) -> tuple[str, ...]: ...


class SceneLike(Protocol):
    """The parts of sim.world.scene.Scene the observer reads."""

    @property
    def kind(self) -> str: ...
    @property
    def terrain(self) -> Terrain: ...
    @property
    def objects(self) -> tuple[SceneObject, ...]: ...


def default_catalogue() -> Mapping[str, CategoryLike]:
    """The project catalogue (sim.world.catalogue.CATEGORIES)."""
    from sim.world.catalogue import CATEGORIES

    return CATEGORIES


def _normalised(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def same_name(a: str, b: str) -> bool:
    """Names equal up to case, spaces and separators ("FireHydrant" == "fire_hydrant")."""
    return _normalised(a) == _normalised(b)


def target_category(
    catalogue: Mapping[str, CategoryLike], target: TargetSpec, target_object: SceneObject
) -> CategoryLike:
    """The catalogue entry of the episode target; the target's name must name its object's category."""
    spec = catalogue.get(target_object.category)
    if spec is None:
        raise ValueError(
            f"target object {target_object.object_id} has category {target_object.category!r}, "
            "which is not in the catalogue"
        )
    if not (same_name(target.name, spec.name) or same_name(target.name, spec.key)):
        raise ValueError(
            f"target name {target.name!r} does not name the target object's category "
            f"{spec.key!r} ({spec.name!r})"
        )
    return spec


def build_cue(spec: CategoryLike, target: TargetSpec) -> TargetCue:
    """The episode-level cue q (`sec:c2`): world knowledge about the category, nothing about where it is."""
    return TargetCue(
        target_name=target.name,
        discriminative_attributes=tuple(spec.discriminative_attributes),
        parts=tuple(spec.parts),
        appearance_by_range=dict(spec.appearance_by_range),
        supportive_contexts=tuple(spec.supportive_contexts),
        suppressive_contexts=tuple(spec.suppressive_contexts),
        confusers=tuple(spec.confusers),
        verification_cues=tuple(spec.verification_cues),
    )
