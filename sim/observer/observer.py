"""The simulated vision-language observer: one rendered view in, the structured observation r_t^v out.

It stands in for a VLM (`sec:c2`, `eq:semantic_observation`) and knows only what the view shows: the
instance ids and depth of the frame, interpreted through the scene's object definitions (category,
attributes, geometry). Its errors come from an ObserverProfile; every draw comes from a generator
seeded by (seed, frame timestamp, view name, per-view call index), so an episode replays identically.

Objects the observation claims as the target (the true target, a same-category look-alike, a
confuser) are carried by match / point / box only and never appear in ``visible_objects``: a listing
that named the target's category only for true claims would tell the decision stack which claims
are right. ``visible_objects`` therefore only ever names objects that have pixels in the view.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from companion.lru import Lru
from companion.types import (
    CameraFrame,
    DistanceBand,
    MatchType,
    SemanticRole,
    SizeClass,
    TargetCue,
    TargetSpec,
    ViewObservation,
    ViewSet,
)
from sim.observer.config import ObserverProfile
from sim.observer.knowledge import CategoryLike, SceneLike, build_cue, default_catalogue, target_category
from sim.observer.realism import (
    MAX_ATTRIBUTE_SLOTS,
    N_SLOTS,
    AttributeCue,
    LatentStates,
    Slot,
    contrast,
    judgements,
    neighbour,
    perturbed_box_and_point,
    realistic_cue,
    viewpoint_cell,
)
from sim.observer.runs import IdRuns
from sim.observer.visibility import (
    SurfaceSamples,
    apparent_size_deg,
    bounding_extent,
    surface_samples,
    visible_fraction,
)
from sim.world.scene import PARTS_PER_OBJECT, SKY_ID, TERRAIN_OBJECT_ID, SceneObject

BoolArray = npt.NDArray[np.bool_]


class _Draw(IntEnum):
    """Slots of the fixed block of uniforms drawn for every view (keeps the stream branch-independent)."""

    DETECT = 0
    SPLIT = 1
    CONFIDENCE = 2
    CUES = 3
    ROLE = 4
    BAND = 5
    CONFUSER = 6
    HALLUCINATE = 7
    HALLUCINATION_PIXEL = 8
    HALLUCINATION_BOX = 9
    WEAK = 10
    JITTER_ROW = 11
    JITTER_COL = 12


_SEEN_FRAMES = 64
"""Frames whose ``_Seen`` is kept: the last 16 view sets."""
_NEARER = {DistanceBand.FAR: DistanceBand.MID, DistanceBand.MID: DistanceBand.NEAR}
_FARTHER = {DistanceBand.NEAR: DistanceBand.MID, DistanceBand.MID: DistanceBand.FAR}


class _Kind(IntEnum):
    """What a claimable object is to the realistic observer (higher: more target-like)."""

    LOOKALIKE = 0
    CONFUSER = 1
    CATEGORY_MATE = 2
    TARGET = 3


class _Extra(IntEnum):
    """Per-view uniforms of a realistic claim (after the per-object blocks)."""

    SPLIT = 0
    CONFIDENCE = 1
    ROLE = 2
    NEIGHBOUR = 3
    SELECT = 4


@dataclass(frozen=True, slots=True)
class _Seen:
    """What one frame shows, from its instance ids."""

    ids: npt.NDArray[np.int32]
    runs: IdRuns
    object_ids: npt.NDArray[np.int64]
    """Objects with visible pixels (terrain and sky excluded), most pixels first."""
    index: dict[int, int]
    """Position of each visible object in ``object_ids``."""
    pixels: npt.NDArray[np.int64]
    size_deg: npt.NDArray[np.float64]
    """Apparent size of each visible object."""
    range_m: npt.NDArray[np.float64]
    """Camera to bounding-extent centre of each visible object."""
    surfaces: tuple[tuple[int, str], ...]
    """Named terrain surfaces (part index, name), most pixels first."""
    non_sky: bool
    min_listed_px: float
    """Pixel count from which an object or surface is named (the listing threshold at this resolution)."""
    hfov_deg: float


@dataclass(frozen=True, slots=True)
class _Claim:
    match: MatchType
    confidence: float
    band: DistanceBand
    role: SemanticRole
    point_uv: tuple[float, float] | None = None
    box_uv: tuple[float, float, float, float] | None = None
    object_id: int | None = None
    cues_met_probability: float | None = None
    """P(all verification cues met); None: the claim does not assert target-level cues."""
    judgement: npt.NDArray[np.float64] | None = None
    """Realistic profiles: the uniforms (latent or fresh, realism.Slot) that judge this claim's cues."""

    @property
    def stop_ready(self) -> bool:
        return self.match.is_target_specific and self.band is DistanceBand.NEAR


class SimulatedObserver:
    """A PerceptionBackend that answers from the rendered view through a fixed error profile."""

    def __init__(
        self,
        scene: SceneLike,
        target_object_id: int,
        target: TargetSpec,
        profile: ObserverProfile,
        seed: int,
        *,
        catalogue: Mapping[str, CategoryLike] | None = None,
    ) -> None:
        self._scene = scene
        self._profile = profile
        self._seed = seed % 2**64
        self._catalogue = default_catalogue() if catalogue is None else catalogue
        self._objects: dict[int, SceneObject] = {o.object_id: o for o in scene.objects}
        if target_object_id not in self._objects:
            raise ValueError(f"target_object_id {target_object_id} is not an object of the scene")
        self._target = target
        self._target_id = target_object_id
        self._spec = target_category(self._catalogue, target, self._objects[target_object_id])
        real = profile.realism
        self._attribute_cues: dict[str, AttributeCue] = {}
        if real is None:
            self._cue = build_cue(self._spec, target)
        else:
            self._cue, self._attribute_cues = realistic_cue(
                self._spec, target, self._objects[target_object_id], real.cue_text, real.attributes, seed
            )
        self._latent = LatentStates(seed)
        # Realistic profiles: the claim probability of each kind of claimable object, relative to recall.
        self._claim_rate: dict[_Kind, float] = (
            {}
            if real is None
            else {
                _Kind.TARGET: 1.0,
                _Kind.CATEGORY_MATE: real.lookalikes.category_mate_probability,
                _Kind.CONFUSER: real.lookalikes.confuser_probability,
                _Kind.LOOKALIKE: real.lookalikes.shape_colour_probability,
            }
        )
        self._contrast: dict[int, float] = {}

        max_id = max(self._objects, default=TERRAIN_OBJECT_ID)
        self._n_ids = PARTS_PER_OBJECT * (max(max_id, TERRAIN_OBJECT_ID) + 1)
        self._centers = np.zeros((max_id + 1, 3))
        self._radii = np.zeros(max_id + 1)
        self._category = [""] * (max_id + 1)
        for oid, obj in self._objects.items():
            ext = bounding_extent(obj)
            self._centers[oid] = ext.center_ned
            self._radii[oid] = ext.radius_m
            self._category[oid] = obj.category
        # Per-object flags indexed by object id: a view filters its visible objects with one
        # lookup instead of a Python loop over them.
        confuser_categories = set(self._spec.confusers)
        self._is_confuser = self._flags(
            oid
            for oid, obj in self._objects.items()
            if oid != target_object_id
            and (
                obj.category in confuser_categories
                or (profile.confusers.same_category and obj.category == self._spec.key)
            )
        )
        self._of_target_category = self._flags(
            oid for oid, obj in self._objects.items() if obj.category == self._spec.key
        )
        self._kinds = self._claimable_kinds()
        self._is_claimable = self._flags(self._kinds)
        self._supportive = frozenset(self._spec.supportive_contexts)
        self._samples: dict[int, SurfaceSamples] = {}
        self._calls: dict[str, int] = {}
        self._seen: Lru[tuple[str, bool, int, int, bytes], tuple[CameraFrame, _Seen]] = Lru(_SEEN_FRAMES)

    # ---- PerceptionBackend ----------------------------------------------------------------------

    async def target_cue(self, target: TargetSpec, views: ViewSet) -> TargetCue:
        """The episode cue q: the category's catalogue knowledge (the views are not needed for it)."""
        self._check_target(target)
        return self._cue

    async def observe(self, frame: CameraFrame, target: TargetSpec, cue: TargetCue | None) -> ViewObservation:
        return self.observe_sync(frame, target, cue)

    # ---- the observation ------------------------------------------------------------------------

    @property
    def profile(self) -> ObserverProfile:
        return self._profile

    @property
    def target(self) -> TargetSpec:
        return self._target

    @property
    def attribute_cues(self) -> Mapping[str, AttributeCue]:
        """The cue's instance-attribute phrases (realistic profiles; empty otherwise)."""
        return self._attribute_cues

    @property
    def cue(self) -> TargetCue:
        """The episode cue q, for the synchronous benchmark path (same as ``target_cue``)."""
        return self._cue

    def observe_sync(self, frame: CameraFrame, target: TargetSpec, cue: TargetCue | None) -> ViewObservation:
        """r_t^v for one view; ``cue`` None means no target-conditioned cue (no cues can be met)."""
        self._check_target(target)
        seen = self._look(frame)
        rng = self._rng(frame)
        u = rng.random(len(_Draw))
        noise = float(rng.standard_normal())

        target_idx = seen.index.get(self._target_id)
        target_fraction = 0.0 if target_idx is None else self.visible_fraction(frame, self._target_id)
        if self._profile.realism is None:
            claim = None if target_idx is None else self._target_claim(seen, target_idx, target_fraction, u)
            claim = claim or self._confuser_claim(seen, u)
        else:
            claim = self._realistic_claim(frame, seen, target_fraction, u, rng)
        claim = claim or self._hallucination(frame, seen, u)

        listed = self._listed(seen, claim)
        scene_categories = self._scene_categories(seen, listed)
        supportive_named = self._supportive.intersection(scene_categories)
        if claim is None and supportive_named:
            claim = self._weak_claim(seen, listed, u)

        similarity = self._similarity(seen, target_idx, target_fraction, bool(supportive_named), noise)
        visible_objects = tuple(dict.fromkeys(self._category[oid] for oid in listed))
        if claim is None:
            return ViewObservation(
                view=frame.name,
                scene_categories=scene_categories,
                visible_objects=visible_objects,
                similarity=similarity,
            )
        return ViewObservation(
            view=frame.name,
            match=claim.match,
            confidence=claim.confidence,
            band=claim.band,
            role=claim.role,
            stop_ready=claim.stop_ready,
            scene_categories=scene_categories,
            visible_objects=visible_objects,
            verification_cues_met=(
                self._cues_met(cue, claim, u[_Draw.CUES], rng)
                if claim.judgement is None
                else self._judged_cues(cue, claim, rng)
            ),
            target_point_uv=claim.point_uv,
            target_box_uv=claim.box_uv,
            similarity=similarity,
        )

    # ---- geometry queries (also used by tests and diagnostics) ----------------------------------

    def visible_fraction(self, frame: CameraFrame, object_id: int) -> float:
        """Share of the object's camera-facing surface samples inside the image and unoccluded."""
        samples = self._samples.get(object_id)
        if samples is None:
            samples = surface_samples(self._objects[object_id], self._profile.visibility.samples_per_object)
            self._samples[object_id] = samples
        ids = self._instance_ids(frame)
        vis = self._profile.visibility
        return visible_fraction(
            frame, samples, object_id, ids, vis.depth_tolerance_m, vis.depth_tolerance_fraction
        )

    def apparent_size_deg(self, frame: CameraFrame, object_id: int) -> float:
        """Angular diameter of the object's bounding extent seen from the frame's camera."""
        distance = float(np.linalg.norm(self._centers[object_id] - frame.tf_camera_to_world[:3, 3]))
        return float(apparent_size_deg(self._radii[object_id], distance))

    # ---- internals ------------------------------------------------------------------------------

    def _flags(self, object_ids: Iterable[int]) -> BoolArray:
        """A flag per object id (indexable by any id of the scene), set for ``object_ids``."""
        flags = np.zeros(self._radii.size, dtype=bool)
        flags[list(object_ids)] = True
        return flags

    def _check_target(self, target: TargetSpec) -> None:
        if target.name != self._target.name:
            raise ValueError(f"this observer was built for target {self._target.name!r}, got {target.name!r}")

    @staticmethod
    def _instance_ids(frame: CameraFrame) -> npt.NDArray[np.int32]:
        if frame.instance_id is None:
            raise ValueError(f"frame {frame.name!r} has no instance ids; the simulated observer needs them")
        return frame.instance_id

    def _rng(self, frame: CameraFrame) -> np.random.Generator:
        call = self._calls.get(frame.name, 0)
        self._calls[frame.name] = call + 1
        key = [self._seed, frame.timestamp_us % 2**64, zlib.crc32(frame.name.encode()), call]
        return np.random.Generator(np.random.PCG64(key))

    def _look(self, frame: CameraFrame) -> _Seen:
        """What the frame shows; kept for the last frames, since a pose met again brings the images
        of its last render (sim.render keeps them)."""
        key = frame.images_key()
        kept = self._seen.get(key)
        if kept is not None:
            return kept[1]
        seen = self._look_anew(frame)
        # The entry holds its frame, so that no other image can take its images' ids.
        self._seen.put(key, (frame, seen))
        return seen

    def _look_anew(self, frame: CameraFrame) -> _Seen:
        ids = self._instance_ids(frame)
        if ids.shape != frame.depth_m.shape:
            raise ValueError(
                f"frame {frame.name!r}: instance ids {ids.shape} and depth {frame.depth_m.shape} differ"
            )
        runs = IdRuns.of(ids)
        counts = runs.counts(self._n_ids)
        if counts.size > self._n_ids:
            raise ValueError(f"frame {frame.name!r} shows instance ids of objects that are not in the scene")
        per_object = counts.reshape(-1, PARTS_PER_OBJECT).sum(axis=1)
        first = TERRAIN_OBJECT_ID + 1
        visible = np.flatnonzero(per_object[first:]) + first
        pixels = per_object[visible]
        order = np.argsort(-pixels, kind="stable")
        visible, pixels = visible[order], pixels[order]
        cam = frame.tf_camera_to_world[:3, 3]
        range_m = np.linalg.norm(self._centers[visible] - cam, axis=1)

        k = frame.depth_intrinsics
        hfov_deg = math.degrees(2.0 * math.atan(k.width / (2.0 * k.fx)))
        min_px = (self._profile.listing.min_visible_deg * k.width / hfov_deg) ** 2
        names = self._scene.terrain.surface_names
        base = TERRAIN_OBJECT_ID * PARTS_PER_OBJECT
        terrain = counts[base : base + min(len(names), PARTS_PER_OBJECT)].tolist()
        # Python's sort is stable: most pixels first, ties in part order.
        by_pixels = sorted(range(len(terrain)), key=lambda i: -terrain[i])
        return _Seen(
            ids=ids,
            runs=runs,
            object_ids=visible,
            index={oid: i for i, oid in enumerate(visible.tolist())},
            pixels=pixels,
            size_deg=apparent_size_deg(self._radii[visible], range_m),
            range_m=range_m,
            surfaces=tuple((i, names[i]) for i in by_pixels if terrain[i] > 0 and terrain[i] >= min_px),
            non_sky=bool(counts[SKY_ID] < ids.size),
            min_listed_px=min_px,
            hfov_deg=hfov_deg,
        )

    @staticmethod
    def _uniform(bounds: tuple[float, float], draw: float) -> float:
        return float(bounds[0] + (bounds[1] - bounds[0]) * draw)

    def _band(self, size_deg: float, true_range_m: float, size_class: SizeClass) -> DistanceBand:
        """b from apparent size and the size-class prior (or the true range for a true_range profile)."""
        prof = self._profile.band
        if prof.source == "true_range":
            range_m = true_range_m
        else:
            half_angle = math.radians(size_deg) / 2.0
            radius = prof.typical_diameter_m.of(size_class) / 2.0
            range_m = radius / math.tan(half_angle) if half_angle > 0.0 else math.inf
        if range_m < prof.bands.near_m[1]:
            return DistanceBand.NEAR
        if range_m < prof.bands.mid_m[1]:
            return DistanceBand.MID
        return DistanceBand.FAR

    def _target_band(self, size_deg: float, true_range_m: float, u: npt.NDArray[np.float64]) -> DistanceBand:
        """Band of a target-specific claim, with the big-target optimism (premature stops)."""
        band = self._band(size_deg, true_range_m, self._spec.size_class)
        if (
            self._spec.size_class is SizeClass.BIG
            and u[_Draw.BAND] < self._profile.band.big_too_near_probability
        ):
            band = _NEARER.get(band, band)
        return band

    def _target_claim(
        self, seen: _Seen, idx: int, fraction: float, u: npt.NDArray[np.float64]
    ) -> _Claim | None:
        det = self._profile.detection
        size = float(seen.size_deg[idx])
        if u[_Draw.DETECT] >= det.probability(size, fraction):
            return None
        comp = self._profile.component
        role = (
            SemanticRole.COMPONENT
            if fraction < comp.below_visible_fraction and u[_Draw.ROLE] < comp.probability
            else SemanticRole.CANONICAL_TARGET
        )
        point, box = self._point_and_box(seen, self._object_ids(self._target_id), u)
        return _Claim(
            match=MatchType.EXACT if u[_Draw.SPLIT] < det.exact_share else MatchType.STRONG_SEMANTIC,
            confidence=self._uniform(det.confidence, u[_Draw.CONFIDENCE]),
            band=self._target_band(size, float(seen.range_m[idx]), u),
            role=role,
            point_uv=point,
            box_uv=box,
            object_id=self._target_id,
            cues_met_probability=(
                det.cues_met_probability
                if fraction >= det.cue_visible_fraction
                else det.cues_met_probability_partial
            ),
        )

    def _confuser_claim(self, seen: _Seen, u: npt.NDArray[np.float64]) -> _Claim | None:
        prof = self._profile.confusers
        best, best_size = -1, -1.0
        for i in np.flatnonzero(self._is_confuser[seen.object_ids]).tolist():
            size = float(seen.size_deg[i])
            if size >= prof.min_size_deg and size > best_size:
                best, best_size = i, size
        draw = u[_Draw.CONFUSER]
        if best < 0 or draw >= prof.exact_probability + prof.strong_probability:
            return None
        oid = int(seen.object_ids[best])
        point, box = self._point_and_box(seen, self._object_ids(oid), u)
        return _Claim(
            match=MatchType.EXACT if draw < prof.exact_probability else MatchType.STRONG_SEMANTIC,
            confidence=self._uniform(prof.confidence, u[_Draw.CONFIDENCE]),
            band=self._target_band(best_size, float(seen.range_m[best]), u),
            role=SemanticRole.CANONICAL_TARGET,
            point_uv=point,
            box_uv=box,
            object_id=oid,
            cues_met_probability=1.0 - prof.cues_unmet_probability,
        )

    def _hallucination(self, frame: CameraFrame, seen: _Seen, u: npt.NDArray[np.float64]) -> _Claim | None:
        prof = self._profile.hallucination
        if not seen.non_sky or u[_Draw.HALLUCINATE] >= prof.probability:
            return None
        flat = np.flatnonzero(seen.ids.ravel() != SKY_ID)
        pixel = int(flat[min(int(u[_Draw.HALLUCINATION_PIXEL] * flat.size), flat.size - 1)])
        height, width = seen.ids.shape
        row, col = divmod(pixel, width)
        pu, pv = (col + 0.5) / width, (row + 0.5) / height
        side = self._uniform(prof.box_size, u[_Draw.HALLUCINATION_BOX])
        half_u, half_v = side / 2.0, side * width / height / 2.0
        box = (max(0.0, pu - half_u), max(0.0, pv - half_v), min(1.0, pu + half_u), min(1.0, pv + half_v))
        return _Claim(
            match=MatchType.STRONG_SEMANTIC,
            confidence=self._uniform(prof.confidence, u[_Draw.CONFIDENCE]),
            band=self._target_band(side * seen.hfov_deg, float(frame.depth_m[row, col]), u),
            role=SemanticRole.CANONICAL_TARGET,
            point_uv=(pu, pv),
            box_uv=box,
            cues_met_probability=prof.cues_met_probability,
        )

    # ---- realistic failure modes (profile.realism) ---------------------------------------------

    def _claimable_kinds(self) -> dict[int, _Kind]:
        """Objects the realistic observer may claim as the target, with what they are to it."""
        confusers = set(self._spec.confusers)
        colour = self._objects[self._target_id].attributes.get("color")
        kinds: dict[int, _Kind] = {}
        for oid, obj in self._objects.items():
            spec = self._catalogue.get(obj.category)
            if oid == self._target_id:
                kinds[oid] = _Kind.TARGET
            elif obj.category == self._spec.key:
                kinds[oid] = _Kind.CATEGORY_MATE
            elif obj.category in confusers:
                kinds[oid] = _Kind.CONFUSER
            elif (
                spec is not None
                and colour is not None
                and spec.size_class is self._spec.size_class
                and obj.attributes.get("color") == colour
            ):
                kinds[oid] = _Kind.LOOKALIKE
        return kinds

    def object_contrast(self, object_id: int) -> float:
        """Luminance contrast (0..1) of the object against the ground under it (realistic recall)."""
        c = self._contrast.get(object_id)
        if c is None:
            centre = self._centers[object_id]
            c = contrast(self._objects[object_id], self._scene.terrain, (float(centre[0]), float(centre[1])))
            self._contrast[object_id] = c
        return c

    def _realistic_claim(
        self,
        frame: CameraFrame,
        seen: _Seen,
        target_fraction: float,
        u: npt.NDArray[np.float64],
        rng: np.random.Generator,
    ) -> _Claim | None:
        """One of the claimable objects the view resolves, judged through latent states.

        Among several resolved ones the claim picks one with probability proportional to its claim
        probability: a visible target does not rule out a confuser claim (no identity oracle)."""
        real = self._profile.realism
        assert real is not None
        n = len(seen.object_ids)
        fresh = rng.random((n, N_SLOTS))
        mixes = rng.random(n)
        extra = rng.random(len(_Extra))
        normals = rng.standard_normal(6)
        cam = frame.tf_camera_to_world[:3, 3]
        scale = real.recall.image_width_px / seen.ids.shape[1]
        resolved: list[tuple[float, int, _Kind, npt.NDArray[np.float64]]] = []
        for i in np.flatnonzero(self._is_claimable[seen.object_ids]).tolist():
            oid = int(seen.object_ids[i])
            kind = self._kinds[oid]
            if kind is _Kind.TARGET and target_fraction < self._profile.detection.min_visible_fraction:
                continue
            size_px = math.sqrt(float(seen.pixels[i])) * scale
            p = real.recall.probability(size_px, self.object_contrast(oid)) * self._claim_rate[kind]
            cell = viewpoint_cell(cam, self._centers[oid], real.latent)
            j = judgements(self._latent.state(oid, cell), fresh[i], mixes[i], real.latent.persistence)
            if j[Slot.RECOGNISE] < p:
                resolved.append((p, i, kind, j))
        if not resolved:
            return None
        weights = np.cumsum([r[0] for r in resolved])
        pick = min(
            int(np.searchsorted(weights, extra[_Extra.SELECT] * weights[-1], side="right")), len(resolved) - 1
        )
        _, idx, kind, j = resolved[pick]
        oid = int(seen.object_ids[idx])
        det, conf = self._profile.detection, self._profile.confusers
        same_category = kind >= _Kind.CATEGORY_MATE
        fraction = target_fraction if kind is _Kind.TARGET else self.visible_fraction(frame, oid)
        if same_category:
            exact = extra[_Extra.SPLIT] < det.exact_share
            confidence = self._uniform(det.confidence, extra[_Extra.CONFIDENCE])
            cues_p = (
                det.cues_met_probability
                if fraction >= det.cue_visible_fraction
                else det.cues_met_probability_partial
            )
        else:
            total = conf.exact_probability + conf.strong_probability
            exact = total > 0.0 and extra[_Extra.SPLIT] < conf.exact_probability / total
            confidence = self._uniform(conf.confidence, extra[_Extra.CONFIDENCE])
            cues_p = real.lookalikes.confuser_cues_met_probability
        comp = self._profile.component
        role = (
            SemanticRole.COMPONENT
            if fraction < comp.below_visible_fraction and extra[_Extra.ROLE] < comp.probability
            else SemanticRole.CANONICAL_TARGET
        )
        point, box = self._realistic_localisation(seen, oid, extra[_Extra.NEIGHBOUR], normals, u)
        return _Claim(
            match=MatchType.EXACT if exact else MatchType.STRONG_SEMANTIC,
            confidence=confidence,
            band=self._judged_band(float(seen.size_deg[idx]), float(seen.range_m[idx]), u, j),
            role=role,
            point_uv=point,
            box_uv=box,
            object_id=oid,
            cues_met_probability=cues_p,
            judgement=j,
        )

    def _judged_band(
        self,
        size_deg: float,
        true_range_m: float,
        u: npt.NDArray[np.float64],
        j: npt.NDArray[np.float64],
    ) -> DistanceBand:
        """The target band (apparent size, big-target optimism), one band off in a share of cells."""
        real = self._profile.realism
        assert real is not None
        band = self._target_band(size_deg, true_range_m, u)
        if j[Slot.BAND_ERROR] < real.band_errors.probability:
            table = _NEARER if j[Slot.BAND_DIRECTION] < real.band_errors.nearer_share else _FARTHER
            band = table.get(band, band)
        return band

    def _realistic_localisation(
        self,
        seen: _Seen,
        object_id: int,
        neighbour_draw: float,
        normals: npt.NDArray[np.float64],
        u: npt.NDArray[np.float64],
    ) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        """Box and point of the claimed object, or now and then of its nearest visible neighbour,
        with errors that grow as the box shrinks."""
        real = self._profile.realism
        assert real is not None
        loc = real.localisation
        located = object_id
        if neighbour_draw < loc.neighbour_probability and len(seen.object_ids) > 1:
            near = neighbour(self._centroids(seen), object_id, loc.neighbour_radius)
            located = object_id if near is None else near
        point, box = self._point_and_box(seen, self._object_ids(located), u)
        return perturbed_box_and_point(box, point, real.recall.image_width_px, loc, normals)

    @staticmethod
    def _centroids(seen: _Seen) -> dict[int, tuple[float, float]]:
        """Image centroid (normalised u, v) of every visible object."""
        height, width = seen.ids.shape
        objects = (seen.ids.ravel() // PARTS_PER_OBJECT).astype(np.int64)
        rows, cols = np.divmod(np.arange(objects.size), width)
        n = int(objects.max()) + 1
        count = np.bincount(objects, minlength=n)
        sum_r = np.bincount(objects, weights=rows, minlength=n)
        sum_c = np.bincount(objects, weights=cols, minlength=n)
        return {
            int(o): ((sum_c[o] / count[o] + 0.5) / width, (sum_r[o] / count[o] + 0.5) / height)
            for o in seen.object_ids
        }

    def _judged_cues(self, cue: TargetCue | None, claim: _Claim, rng: np.random.Generator) -> tuple[str, ...]:
        """Category-level cues met alike by every instance of the category (all, or a subset when the
        cell's judgement fails); instance attributes met by the truth, judged wrong in a share of cells."""
        real = self._profile.realism
        assert real is not None and claim.judgement is not None and claim.object_id is not None
        if cue is None or not cue.verification_cues:
            return ()
        j = claim.judgement
        category = [c for c in cue.verification_cues if c not in self._attribute_cues]
        met = set(category)
        if category and claim.cues_met_probability is not None and j[Slot.CUES] >= claim.cues_met_probability:
            keep_draws = rng.random(len(category))
            keep = keep_draws < self._profile.cues.unmet_keep_probability
            if keep.all():
                keep[int(np.argmax(keep_draws))] = False
            met = {c for c, k in zip(category, keep, strict=True) if k}
        attributes = self._objects[claim.object_id].attributes
        for k, phrase in enumerate(c for c in cue.verification_cues if c in self._attribute_cues):
            a = self._attribute_cues[phrase]
            wrong = j[Slot.ATTRIBUTE + k % MAX_ATTRIBUTE_SLOTS] < real.attributes.error_probability
            if (attributes.get(a.key) == a.value) != wrong:
                met.add(phrase)
        return tuple(c for c in cue.verification_cues if c in met)

    def _listed(self, seen: _Seen, claim: _Claim | None) -> tuple[int, ...]:
        """Visible objects the model names: big enough, and not of the target's category nor claimed."""
        named = (seen.pixels >= seen.min_listed_px) & ~self._of_target_category[seen.object_ids]
        if claim is not None and claim.object_id is not None:
            named &= seen.object_ids != claim.object_id
        return tuple(seen.object_ids[named].tolist())

    def _scene_categories(self, seen: _Seen, listed: tuple[int, ...]) -> tuple[str, ...]:
        if not seen.non_sky:
            return ()
        names = [self._scene.kind, *(name for _, name in seen.surfaces), *(self._category[o] for o in listed)]
        return tuple(dict.fromkeys(names))

    def _weak_claim(self, seen: _Seen, listed: tuple[int, ...], u: npt.NDArray[np.float64]) -> _Claim | None:
        prof = self._profile.context
        if u[_Draw.WEAK] >= prof.weak_probability:
            return None
        confidence = self._uniform(prof.confidence, u[_Draw.CONFIDENCE])
        for oid in listed:
            if self._category[oid] in self._supportive:
                idx = seen.index[oid]
                size_class = self._size_class_of(self._category[oid])
                band = (
                    DistanceBand.UNKNOWN
                    if size_class is None
                    else self._band(float(seen.size_deg[idx]), float(seen.range_m[idx]), size_class)
                )
                point, box = self._point_and_box(seen, self._object_ids(oid), u)
                return _Claim(
                    MatchType.WEAK_CONTEXTUAL, confidence, band, SemanticRole.ADJACENT_OBJECT, point, box, oid
                )
        for part, name in seen.surfaces:
            if name in self._supportive:
                surface_id = TERRAIN_OBJECT_ID * PARTS_PER_OBJECT + part
                point, box = self._point_and_box(seen, range(surface_id, surface_id + 1), u)
                return _Claim(
                    MatchType.WEAK_CONTEXTUAL,
                    confidence,
                    DistanceBand.UNKNOWN,
                    SemanticRole.AMBIGUOUS,
                    point,
                    box,
                )
        return _Claim(MatchType.WEAK_CONTEXTUAL, confidence, DistanceBand.UNKNOWN, SemanticRole.AMBIGUOUS)

    def _size_class_of(self, category: str) -> SizeClass | None:
        spec = self._catalogue.get(category)
        if spec is not None:
            return spec.size_class
        return self._profile.band.scenery_size_class.get(category)

    @staticmethod
    def _object_ids(object_id: int) -> range:
        """The instance ids of the object's parts."""
        return range(object_id * PARTS_PER_OBJECT, (object_id + 1) * PARTS_PER_OBJECT)

    def _point_and_box(
        self, seen: _Seen, ids: range, u: npt.NDArray[np.float64]
    ) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        """The pixel showing ``ids`` nearest their centroid (with jitter) and the bounding box of them."""
        region = seen.runs.region(ids.start, ids.stop)
        (near_r, near_c), (r0, r1), (c0, c1) = region.nearest, region.rows, region.cols
        jitter = self._profile.pointing.jitter_px
        height, width = seen.ids.shape
        row = min(max(near_r + int(u[_Draw.JITTER_ROW] * (2 * jitter + 1)) - jitter, 0), height - 1)
        col = min(max(near_c + int(u[_Draw.JITTER_COL] * (2 * jitter + 1)) - jitter, 0), width - 1)
        point = ((col + 0.5) / width, (row + 0.5) / height)
        box = (c0 / width, r0 / height, (c1 + 1) / width, (r1 + 1) / height)
        return point, box

    def _cues_met(
        self, cue: TargetCue | None, claim: _Claim, draw: float, rng: np.random.Generator
    ) -> tuple[str, ...]:
        if cue is None or claim.cues_met_probability is None or not cue.verification_cues:
            return ()
        cues = cue.verification_cues
        if draw < claim.cues_met_probability:
            return cues
        keep_draws = rng.random(len(cues))
        keep = keep_draws < self._profile.cues.unmet_keep_probability
        if keep.all():
            keep[int(np.argmax(keep_draws))] = False
        return tuple(c for c, k in zip(cues, keep, strict=True) if k)

    def _similarity(
        self,
        seen: _Seen,
        target_idx: int | None,
        target_fraction: float,
        supportive_named: bool,
        noise: float,
    ) -> float:
        prof = self._profile.similarity
        signal = prof.context_level if supportive_named else 0.0
        if target_idx is not None:
            size = float(seen.size_deg[target_idx])
            signal = max(signal, prof.target_gain * min(1.0, size / prof.saturation_deg) * target_fraction)
        for size in seen.size_deg[self._is_confuser[seen.object_ids]].tolist():
            signal = max(signal, prof.confuser_level * min(1.0, size / prof.saturation_deg))
        return float(min(1.0, max(0.0, prof.base + signal + prof.noise_sd * noise)))
