"""The two prompts of `fig:prompt_structure` and the sanitiser for text that enters any prompt.

Episode-level cue generation: target name, size class, description and the initial front, left and
right views -> q. Step-level per-view reasoning: one current view, the target and q -> r_t^v. The cue
prompt is not action-oriented and the per-view prompt never regenerates the cue.
"""

from __future__ import annotations

import re

from companion.geometry import MOUNTS_BY_NAME
from companion.perception.backends.chat import ChatRequest, ImagePart, fit_image
from companion.perception.backends.config import VlmConfig
from companion.perception.backends.schemas import (
    CUE_SCHEMA_NAME,
    RANGES,
    VIEW_SCHEMA_NAME,
    cue_schema,
    view_schema,
)
from companion.planning.config import DistanceBands
from companion.types import CameraFrame, SizeClass, TargetCue, TargetSpec, ViewSet

CUE_VIEWS: tuple[str, ...] = ("front", "left", "right")
"""The episode-initial views the cue is built from (`sec:c2`)."""

# Model control tokens (ChatML, Qwen vision and tool markers, reasoning tags) and ASCII controls.
_CONTROL_TOKEN = re.compile(
    r"<\|[^<>|]{0,64}\|>|</?\s*(?:think|tool_call|tool_response|im_start|im_end|endoftext)\s*>",
    re.IGNORECASE,
)
_ASCII_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f]")

SIZE_CLASS_TEXT: dict[SizeClass, str] = {
    SizeClass.SMALL: "small: footprint up to about 2 m², e.g. a bin, a hydrant, a bench",
    SizeClass.MID: "mid: roughly car-sized footprint",
    SizeClass.BIG: "big: larger than a car, e.g. a truck, a shed, a container",
}

PERCEPTION_SYSTEM = (
    "You are the visual perception module of a search drone. You judge aerial camera images with "
    "respect to one search target and answer with a single JSON object that follows the requested "
    "fields, with no other text. Be conservative: surroundings, parts and look-alikes are not the target."
)


def sanitize_text(text: str, max_chars: int) -> str:
    """User or model text made safe for a prompt: control tokens removed (repeatedly, so that a
    token split around another reassembles into nothing), leftover ``<|``/``|>`` broken up,
    whitespace collapsed, cut to ``max_chars``."""
    previous = None
    while previous != text:
        previous = text
        text = _CONTROL_TOKEN.sub(" ", text)
    text = _ASCII_CONTROL.sub(" ", text).replace("<|", "< |").replace("|>", "| >")
    return " ".join(text.split())[:max_chars]


def view_direction(view: str) -> str:
    """Where a rig view looks, in words, from its mount."""
    mount = MOUNTS_BY_NAME.get(view)
    if mount is None:
        return "a camera view"
    if mount.pitch_down_deg >= 90.0:
        return "looking straight down at the ground below the drone"
    if mount.yaw_deg == 0.0:
        where = "looking ahead along the drone's heading"
    else:
        side = "left" if mount.yaw_deg < 0 else "right"
        where = f"looking {abs(mount.yaw_deg):.0f} degrees to the {side} of the heading"
    return f"{where}, tilted {mount.pitch_down_deg:.0f} degrees down" if mount.pitch_down_deg > 0 else where


def _band_text(bands: DistanceBands) -> str:
    return (
        f"near (up to {bands.near_m[1]:.0f} m), mid ({bands.mid_m[0]:.0f}-{bands.mid_m[1]:.0f} m), "
        f"far (beyond {bands.far_m[0]:.0f} m)"
    )


def _target_text(target: TargetSpec, cfg: VlmConfig) -> str:
    n = cfg.prompt.max_user_text_chars
    return (
        f"Search target: {sanitize_text(target.name, n)}\n"
        f"Size class: {SIZE_CLASS_TEXT[target.size_class]}\n"
        f"Description: {sanitize_text(target.description, n)}"
    )


def _cue_text(cue: TargetCue, cfg: VlmConfig) -> str:
    n, k = cfg.prompt.max_user_text_chars, cfg.prompt.max_cue_items

    def items(values: tuple[str, ...]) -> str:
        return "; ".join(sanitize_text(v, n) for v in values[:k]) or "(none given)"

    ranges = "; ".join(
        f"{r}: {sanitize_text(cue.appearance_by_range[r], n)}" for r in RANGES if r in cue.appearance_by_range
    )
    return "\n".join(
        (
            "Target cue for this episode:",
            f"- distinguishing attributes: {items(cue.discriminative_attributes)}",
            f"- parts: {items(cue.parts)}",
            f"- verification cues: {items(cue.verification_cues)}",
            f"- appearance by range: {ranges or '(none given)'}",
            f"- supportive contexts: {items(cue.supportive_contexts)}",
            f"- suppressive contexts: {items(cue.suppressive_contexts)}",
            f"- confusers: {items(cue.confusers)}",
        )
    )


def cue_request(target: TargetSpec, views: ViewSet, cfg: VlmConfig, bands: DistanceBands) -> ChatRequest:
    """The episode-level cue prompt over the initial front, left and right views."""
    k = cfg.parsing.max_list_items
    px = cfg.chat.image_max_side_px
    images = tuple(
        ImagePart(f"Initial {v} view ({view_direction(v)}):", fit_image(views[v].rgb, px))
        for v in CUE_VIEWS
        if v in views.frames
    )
    user = "\n".join(
        (
            _target_text(target, cfg),
            "",
            "The images are the drone's views at the start of this search. Build a target-conditioned "
            "cue that will help interpret later views. Do not plan any motion.",
            "- discriminative_attributes: visual attributes that tell this target apart from similar "
            "objects.",
            "- parts: the target's visible components (its part-whole structure).",
            "- verification_cues: what must be visible to confirm the complete target rather than a part "
            "or a look-alike.",
            f"- appearance_by_range: how the target looks at each range, {_band_text(bands)}; keys "
            + ", ".join(RANGES)
            + ".",
            "- supportive_contexts: scene types and objects where this target is typically found (use what "
            "the images show where it helps).",
            "- suppressive_contexts: scene types and objects where it is unlikely, signs of a false "
            "positive.",
            "- confusers: objects likely to be mistaken for the target and the rejection cue for each.",
            f"Use short phrases of a few words, at most {k} per list. Answer with the JSON object only.",
        )
    )
    return ChatRequest(
        system=PERCEPTION_SYSTEM,
        images=images,
        user=user,
        schema_name=CUE_SCHEMA_NAME,
        schema=cue_schema(k),
        max_tokens=cfg.cue_max_tokens,
    )


def view_request(
    frame: CameraFrame, target: TargetSpec, cue: TargetCue | None, cfg: VlmConfig, bands: DistanceBands
) -> ChatRequest:
    """The step-level per-view reasoning prompt for one current view."""
    k = cfg.parsing.max_list_items
    cue_part = _cue_text(cue, cfg) if cue is not None else "No target cue is available for this episode."
    user = "\n".join(
        (
            _target_text(target, cfg),
            cue_part,
            "",
            f"The image is the drone's {frame.name} camera view, {view_direction(frame.name)}. Judge it "
            "for the search target:",
            "- scene_categories: the kinds of scene visible (e.g. road, parking lot, lawn, forest).",
            "- visible_objects: the main objects you can see.",
            "- verification_cues_met: the verification cues of the cue above that this view clearly shows.",
            '- match_type: "exact" when the complete target is clearly visible and verified; '
            '"strong_semantic" when an object very likely to be the target is visible but not fully '
            'verified; "weak_contextual" when only surroundings, a part or a look-alike suggest the '
            'target may be near; "none" otherwise.',
            '- semantic_role: "canonical_target" (the whole target), "component" (only a part of it), '
            '"adjacent_object" (something next to or typical of it) or "ambiguous".',
            "- confidence: from 0 to 1, how sure you are of match_type.",
            f"- distance_band: range of the claimed target: {_band_text(bands)}, or unknown.",
            "- target_point: [u, v] the target's centre in the image, u = x / width, v = y / height, both "
            "in [0, 1]; null without a target-level match.",
            "- target_box: [u_min, v_min, u_max, v_max] normalised the same way, or null.",
            "- stop_ready: true only when the complete target is clearly visible and near enough to stop "
            "beside it.",
            "Contextual support is not target evidence: never claim exact or strong_semantic from "
            f"surroundings alone. At most {k} entries per list. Answer with the JSON object only.",
        )
    )
    image = ImagePart(f"{frame.name} view:", fit_image(frame.rgb, cfg.chat.image_max_side_px))
    return ChatRequest(
        system=PERCEPTION_SYSTEM,
        images=(image,),
        user=user,
        schema_name=VIEW_SCHEMA_NAME,
        schema=view_schema(k),
        max_tokens=cfg.view_max_tokens,
    )
