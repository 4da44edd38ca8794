"""Error profiles of the simulated vision-language observer, loaded from ``sim/observer/profiles/*.yaml``.

Every field is required: a profile file states every number it uses, so that the observer's error
model is fixed by the file (the issue that defines it), never by a default hidden in code.
Symbols follow `eq:semantic_observation`: match type m, confidence kappa, band b, role rho,
stop readiness zeta.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from companion.config import ConfigError, load_yaml, parse_config
from companion.configbase import StrictModel
from companion.planning.config import DistanceBands
from companion.types import SizeClass

PROFILES_DIR = Path(__file__).resolve().parent / "profiles"

Probability = Annotated[float, Field(ge=0.0, le=1.0)]


def _ordered(pair: tuple[float, float]) -> tuple[float, float]:
    if pair[0] > pair[1]:
        raise ValueError(f"lower bound {pair[0]} exceeds upper bound {pair[1]}")
    return pair


ProbabilityRange = Annotated[tuple[Probability, Probability], AfterValidator(_ordered)]
"""A closed interval [low, high] inside [0, 1]; draws are uniform on it."""


class DetectionProfile(StrictModel):
    """Detection of the true target and what the model says about it."""

    min_size_deg: float = Field(ge=0.0)
    """Below this apparent size (angular diameter of the bounding extent) the target is never detected."""
    full_size_deg: float = Field(ge=0.0)
    """At and above this apparent size the size term reaches ``max_probability`` (linear ramp between)."""
    max_probability: Probability
    """Detection probability of a large, fully visible target."""
    scale_by_visible_fraction: bool
    """Multiply the size term by the target's visible fraction (occlusion and image-border cut)."""
    min_visible_fraction: Probability
    """Below this visible fraction the target is never detected."""
    exact_share: Probability
    """P(m = exact | detected); the rest are strong_semantic claims."""
    confidence: ProbabilityRange
    """kappa of a target detection, uniform on this interval."""
    cues_met_probability: Probability
    """P(all core verification cues met | detected, visible fraction >= cue_visible_fraction)."""
    cues_met_probability_partial: Probability
    """P(all core verification cues met | detected, visible fraction < cue_visible_fraction)."""
    cue_visible_fraction: Probability
    """Visible fraction from which ``cues_met_probability`` applies."""

    @model_validator(mode="after")
    def _ramp_ordered(self) -> DetectionProfile:
        if self.full_size_deg < self.min_size_deg:
            raise ValueError("detection.full_size_deg must be >= detection.min_size_deg")
        return self

    def probability(self, size_deg: float, visible_fraction: float) -> float:
        """P(detected) for a target of apparent size ``size_deg`` with ``visible_fraction`` visible."""
        if size_deg < self.min_size_deg or visible_fraction < self.min_visible_fraction:
            return 0.0
        span = self.full_size_deg - self.min_size_deg
        ramp = 1.0 if span <= 0.0 else min(1.0, (size_deg - self.min_size_deg) / span)
        p = self.max_probability * ramp
        return p * visible_fraction if self.scale_by_visible_fraction else p


class ComponentProfile(StrictModel):
    """Part-whole confusion: a mostly hidden target is reported as a component (rho = component)."""

    below_visible_fraction: Probability
    """A target claim with less than this visible fraction may be given the component role."""
    probability: Probability
    """P(rho = component | target claim with visible fraction below the threshold)."""


class ConfuserProfile(StrictModel):
    """Look-alike objects (CategorySpec.confusers) claimed as the target."""

    min_size_deg: float = Field(ge=0.0)
    """A confuser is claimable only at or above this apparent size."""
    exact_probability: Probability
    """P(m = exact) per view that shows a claimable confuser."""
    strong_probability: Probability
    """P(m = strong_semantic) per view that shows a claimable confuser."""
    confidence: ProbabilityRange
    """kappa of a confuser claim, uniform on this interval."""
    cues_unmet_probability: Probability
    """P(core verification cues not all met | confuser claim)."""
    same_category: bool
    """Treat other objects of the target's own category (not the target) as confusers too."""

    @model_validator(mode="after")
    def _total(self) -> ConfuserProfile:
        if self.exact_probability + self.strong_probability > 1.0:
            raise ValueError("confusers.exact_probability + confusers.strong_probability must be <= 1")
        return self


class ContextProfile(StrictModel):
    """Weak contextual matches from supportive contexts (CategorySpec.supportive_contexts)."""

    weak_probability: Probability
    """P(m = weak_contextual) per view with a supportive context and no stronger claim."""
    confidence: ProbabilityRange
    """kappa of a weak contextual match, uniform on this interval."""


class TypicalDiameters(StrictModel):
    """Size-class prior: typical diameter (m) of an object's bounding extent per size class."""

    small: float = Field(gt=0.0)
    mid: float = Field(gt=0.0)
    big: float = Field(gt=0.0)

    def of(self, size_class: SizeClass) -> float:
        return float(getattr(self, str(size_class)))


class BandProfile(StrictModel):
    """Distance band b of a claim and stop readiness zeta (zeta = True iff b = near)."""

    source: Literal["apparent_size", "true_range"]
    """apparent_size: range implied by the apparent size and the size-class prior (what the image shows);
    true_range: the true camera-to-object range (the debugging oracle)."""
    bands: DistanceBands
    """Metric extents of near / mid / far."""
    typical_diameter_m: TypicalDiameters
    """The size-class prior used to turn apparent size into an implied range."""
    big_too_near_probability: Probability
    """P(b is one band nearer than implied | claim, big target): the premature-stop failure."""
    scenery_size_class: dict[str, SizeClass]
    """Size class assumed for scenery categories (e.g. building, tree) used as supportive contexts."""


class HallucinationProfile(StrictModel):
    """Strong semantic claims at a random image point, with nothing target-like there."""

    probability: Probability
    """P(hallucinated strong_semantic claim) per view with no real claim."""
    confidence: ProbabilityRange
    """kappa of a hallucinated claim, uniform on this interval."""
    box_size: ProbabilityRange
    """Side of the hallucinated box as a fraction of the image width, uniform on this interval."""
    cues_met_probability: Probability
    """P(all core verification cues claimed met | hallucination)."""


class CueProfile(StrictModel):
    """Which verification cues an observation reports as met when not all are."""

    unmet_keep_probability: Probability
    """Each cue is still reported met with this probability (at least one is always dropped)."""


class PointingProfile(StrictModel):
    """Where the claimed image point lies."""

    jitter_px: int = Field(ge=0)
    """Uniform jitter (pixels of the id image, each axis) around a pixel of the claimed object."""


class ListingProfile(StrictModel):
    """Which visible things the model names in scene_categories and visible_objects."""

    min_visible_deg: float = Field(ge=0.0)
    """An object or surface is named when sqrt(visible pixels) * degrees-per-pixel reaches this."""


class SimilarityProfile(StrictModel):
    """Image-text similarity for the CLIP-H baseline.

    s = clip(base + max(target_gain * min(1, theta_t / saturation_deg) * f_t,
                        confuser_level * min(1, theta_c / saturation_deg),
                        context_level * [supportive context named]) + N(0, noise_sd), 0, 1)
    with theta the apparent size and f_t the target's visible fraction.
    """

    base: Probability
    target_gain: Probability
    confuser_level: Probability
    context_level: Probability
    saturation_deg: float = Field(gt=0.0)
    noise_sd: float = Field(ge=0.0)


class VisibilityProfile(StrictModel):
    """Visible fraction: share of camera-facing surface sample points in the image and unoccluded."""

    samples_per_object: int = Field(ge=20, le=2000)
    """Surface sample points drawn per object (once, cached)."""
    depth_tolerance_m: float = Field(ge=0.0)
    """Absolute slack of the depth test."""
    depth_tolerance_fraction: float = Field(ge=0.0)
    """Slack of the depth test proportional to the point's range."""


class RecallProfile(StrictModel):
    """Recall from the object's linear size in the pixels a VLM is given, and its contrast.

    p = max_probability * sigmoid((px - mid_px) / scale_px) * contrast term, 0 below ``min_px``;
    px = sqrt(visible pixels of the object) rescaled to ``image_width_px``.
    """

    image_width_px: int = Field(gt=0)
    """Width of the image the VLM sees (the mission's RGB width, CameraConfig.rgb_size); the id image
    is rescaled to it, because the observer's instance ids are rendered at the (smaller) depth size."""
    min_px: float = Field(ge=0.0)
    """Below this linear size the object is never resolved."""
    mid_px: float = Field(gt=0.0)
    """Linear size at which recall is half of ``max_probability``."""
    scale_px: float = Field(gt=0.0)
    """Width of the logistic ramp."""
    max_probability: Probability
    """Recall of a large, high-contrast object."""
    low_contrast_factor: Probability
    """Multiplier of recall for an object whose luminance equals its background's (no contrast)."""
    full_contrast: float = Field(gt=0.0, le=1.0)
    """Luminance difference (0..1) from which the contrast term is 1 (linear between)."""

    def probability(self, size_px: float, contrast: float) -> float:
        """P(resolved) for an object ``size_px`` wide with luminance contrast ``contrast`` (0..1)."""
        if size_px < self.min_px:
            return 0.0
        ramp = 1.0 / (1.0 + math.exp(-(size_px - self.mid_px) / self.scale_px))
        c = min(1.0, max(0.0, contrast) / self.full_contrast)
        return self.max_probability * ramp * (self.low_contrast_factor + (1.0 - self.low_contrast_factor) * c)


class LatentProfile(StrictModel):
    """Errors correlated in space and time: a latent state per (object, viewpoint cell).

    The cell is (bearing sector of the camera seen from the object, range band). Its state is drawn
    once per episode from (episode seed, object id, cell) and decides recognition, confusion, cue and
    attribute judgements and the band error, so a repeated look from a similar place repeats them.
    """

    bearing_sector_deg: float = Field(gt=0.0, le=360.0)
    """Width of a bearing sector."""
    range_edges_m: tuple[float, ...] = Field(min_length=1)
    """Edges of the range bands (increasing); n edges make n + 1 bands."""
    persistence: Probability
    """P(a view's judgements of an object follow its cell's latent state); else they are drawn afresh."""

    @model_validator(mode="after")
    def _increasing(self) -> LatentProfile:
        if any(b <= a for a, b in zip(self.range_edges_m, self.range_edges_m[1:], strict=False)):
            raise ValueError("latent.range_edges_m must be strictly increasing")
        return self


class LookalikeProfile(StrictModel):
    """Which non-target objects are claimed as the target, per latent cell (times their recall)."""

    category_mate_probability: Probability
    """P(an instance of the target's category, not the target, is claimed | resolved)."""
    confuser_probability: Probability
    """P(a confuser category's object is claimed | resolved)."""
    shape_colour_probability: Probability
    """P(a catalogue object of the target's size class and colour is claimed | resolved): the
    hallucinations that cluster on look-alike shapes."""
    confuser_cues_met_probability: Probability
    """P(the category-level cues are all judged met | a claim on a non-category object)."""


class AttributeProfile(StrictModel):
    """Instance-specific attributes (colour, state) in the cue and how they are judged."""

    max_cues: int = Field(ge=0)
    """Instance attributes of the description turned into verification cues, at most."""
    error_probability: Probability
    """P(an attribute is judged wrong: met though absent or unmet though present), per object and cell."""


class LocalisationProfile(StrictModel):
    """Box and point errors that grow as the object shrinks.

    Each box edge and the point move by N(0, sigma * side) with
    sigma = min(max_sigma, base_sigma + small_px * sigma_at_small / side_px).
    """

    base_sigma: float = Field(ge=0.0)
    """Relative edge error of a large object."""
    small_px: float = Field(gt=0.0)
    """Reference side (pixels of the VLM image) at which the size term equals ``sigma_at_small``."""
    sigma_at_small: float = Field(ge=0.0)
    max_sigma: float = Field(ge=0.0)
    neighbour_probability: Probability
    """P(box and point land on the visible object nearest the claimed one, when one is near)."""
    neighbour_radius: float = Field(gt=0.0, le=1.0)
    """'Near': centroids within this fraction of the image width."""

    def sigma(self, side_px: float) -> float:
        return min(self.max_sigma, self.base_sigma + self.sigma_at_small * self.small_px / max(side_px, 1.0))


class BandErrorProfile(StrictModel):
    """Distance bands judged with errors for every size class (persistent per object and cell)."""

    probability: Probability
    """P(the band is one off the implied one)."""
    nearer_share: Probability
    """Share of those errors that are one band too near (the rest one band too far)."""


class CueTextProfile(StrictModel):
    """The episode cue as a language model writes it from the target's description."""

    keep_probability: Probability
    """Each catalogue-knowledge item (cue, part, context, confuser) is kept with this probability
    (at least one per list)."""
    wrong_attribute_probability: Probability
    """P(one instance attribute in the cue names another of the target's values: a misread)."""


class RealismProfile(StrictModel):
    """A realistic VLM's failure modes (issue #14); absent, the observer behaves as before."""

    recall: RecallProfile
    latent: LatentProfile
    lookalikes: LookalikeProfile
    attributes: AttributeProfile
    localisation: LocalisationProfile
    band_errors: BandErrorProfile
    cue_text: CueTextProfile


class ObserverProfile(StrictModel):
    """One complete error profile of the simulated observer."""

    name: str
    description: str
    detection: DetectionProfile
    component: ComponentProfile
    confusers: ConfuserProfile
    context: ContextProfile
    band: BandProfile
    hallucination: HallucinationProfile
    cues: CueProfile
    pointing: PointingProfile
    listing: ListingProfile
    similarity: SimilarityProfile
    visibility: VisibilityProfile
    realism: RealismProfile | None = None
    """Realistic failure modes; None (vlm-default, oracle): the independent per-view error model."""


def available_profiles() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in PROFILES_DIR.glob("*.yaml")))


def load_profile(name_or_path: str | Path) -> ObserverProfile:
    """Load a profile by name (``sim/observer/profiles/<name>.yaml``) or by path to a YAML file.

    Raises ConfigError naming the file and the field path of any problem.
    """
    text = str(name_or_path)
    path = Path(text)
    if path.suffix not in (".yaml", ".yml") and path.parent == Path("."):
        path = PROFILES_DIR / f"{text}.yaml"
        if not path.is_file():
            raise ConfigError(
                f"observer profile {text!r}: not found in {PROFILES_DIR}; available: "
                f"{', '.join(available_profiles())} (or pass a path to a YAML file)"
            )
    return parse_config(ObserverProfile, _with_base(load_yaml(path), path), str(path))


def _with_base(data: object, path: Path) -> object:
    """A profile with ``extends: <name>``: that packaged profile with this one's fields merged over it
    (nested mappings field by field), so a variant states only what it changes."""
    if not isinstance(data, dict) or "extends" not in data:
        return data
    data = dict(data)
    base_name = str(data.pop("extends"))
    base_path = PROFILES_DIR / f"{base_name}.yaml"
    if not base_path.is_file():
        raise ConfigError(
            f"{path}: extends: no packaged profile {base_name!r}; "
            f"available: {', '.join(available_profiles())}"
        )
    return _merged(_with_base(load_yaml(base_path), base_path), data)


def _merged(base: object, over: object) -> object:
    if isinstance(base, dict) and isinstance(over, dict):
        return {**base, **{k: _merged(base.get(k), v) for k, v in over.items()}}
    return over
