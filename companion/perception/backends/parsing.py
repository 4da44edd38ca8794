"""Lenient parsing of model answers into the observation contract, with a parse status.

The pipeline: drop reasoning blocks and code fences, take the first JSON object (repairing a
truncated one by cutting back to the last complete value and closing what is open), then read each
field on its own, mapping synonyms, percentages and other coordinate scales, and falling back to the
field's safe default when the value cannot be read. ``OK``: every field present and well formed;
``REPAIRED``: something had to be repaired or defaulted; ``FALLBACK``: no JSON object with any
known field. A fallback observation is ``ViewObservation.empty``: no match, never stop-ready.
"""

from __future__ import annotations

import itertools
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any, TypeVar

from companion.perception.backends.config import ParsingConfig
from companion.perception.backends.schemas import RANGES
from companion.types import (
    Action,
    DistanceBand,
    MatchType,
    ParseStatus,
    SemanticRole,
    TargetCue,
    ViewObservation,
)

E = TypeVar("E", bound=StrEnum)

_THINK_BLOCK = re.compile(r"<think>.*?</think>", re.DOTALL | re.IGNORECASE)
_THINK_OPEN = re.compile(r"<think>", re.IGNORECASE)
_THINK_CLOSE = re.compile(r"</think>", re.IGNORECASE)
_FENCE = re.compile(r"```[A-Za-z0-9_-]*")
_OPEN_BRACE = re.compile(r"\{")
_TRAILING_COMMA = re.compile(r",\s*([}\]])")
_KEY_CHARS = re.compile(r"[\s\-]+")
_LIST_SPLIT = re.compile(r"[,;\n]")

MATCH_SYNONYMS: dict[str, MatchType] = {
    "exact_match": MatchType.EXACT,
    "exactly": MatchType.EXACT,
    "strong": MatchType.STRONG_SEMANTIC,
    "strong_match": MatchType.STRONG_SEMANTIC,
    "strong_semantic_match": MatchType.STRONG_SEMANTIC,
    "semantic": MatchType.STRONG_SEMANTIC,
    "likely": MatchType.STRONG_SEMANTIC,
    "weak": MatchType.WEAK_CONTEXTUAL,
    "weak_match": MatchType.WEAK_CONTEXTUAL,
    "contextual": MatchType.WEAK_CONTEXTUAL,
    "context": MatchType.WEAK_CONTEXTUAL,
    "partial": MatchType.WEAK_CONTEXTUAL,
    "partial_match": MatchType.WEAK_CONTEXTUAL,
    "possible": MatchType.WEAK_CONTEXTUAL,
    "no": MatchType.NONE,
    "no_match": MatchType.NONE,
    "not_visible": MatchType.NONE,
    "absent": MatchType.NONE,
    "null": MatchType.NONE,
    "n/a": MatchType.NONE,
}
ROLE_SYNONYMS: dict[str, SemanticRole] = {
    "canonical": SemanticRole.CANONICAL_TARGET,
    "target": SemanticRole.CANONICAL_TARGET,
    "whole": SemanticRole.CANONICAL_TARGET,
    "whole_target": SemanticRole.CANONICAL_TARGET,
    "full_target": SemanticRole.CANONICAL_TARGET,
    "part": SemanticRole.COMPONENT,
    "target_part": SemanticRole.COMPONENT,
    "partial": SemanticRole.COMPONENT,
    "adjacent": SemanticRole.ADJACENT_OBJECT,
    "nearby_object": SemanticRole.ADJACENT_OBJECT,
    "context": SemanticRole.ADJACENT_OBJECT,
    "unclear": SemanticRole.AMBIGUOUS,
    "uncertain": SemanticRole.AMBIGUOUS,
    "unknown": SemanticRole.AMBIGUOUS,
    "none": SemanticRole.AMBIGUOUS,
}
BAND_SYNONYMS: dict[str, DistanceBand] = {
    "close": DistanceBand.NEAR,
    "close_range": DistanceBand.NEAR,
    "short": DistanceBand.NEAR,
    "near_range": DistanceBand.NEAR,
    "medium": DistanceBand.MID,
    "middle": DistanceBand.MID,
    "mid_range": DistanceBand.MID,
    "moderate": DistanceBand.MID,
    "distant": DistanceBand.FAR,
    "far_away": DistanceBand.FAR,
    "far_range": DistanceBand.FAR,
    "long": DistanceBand.FAR,
    "none": DistanceBand.UNKNOWN,
    "n/a": DistanceBand.UNKNOWN,
    "not_visible": DistanceBand.UNKNOWN,
}
ACTION_SYNONYMS: dict[str, Action] = {
    "move_forward": Action.FORWARD,
    "fly_forward": Action.FORWARD,
    "go_forward": Action.FORWARD,
    "ahead": Action.FORWARD,
    "move_left": Action.LEFT,
    "fly_left": Action.LEFT,
    "strafe_left": Action.LEFT,
    "move_right": Action.RIGHT,
    "fly_right": Action.RIGHT,
    "strafe_right": Action.RIGHT,
    "up": Action.ASCEND,
    "climb": Action.ASCEND,
    "move_up": Action.ASCEND,
    "down": Action.DESCEND,
    "move_down": Action.DESCEND,
    "turn_left": Action.ROTATE_LEFT,
    "yaw_left": Action.ROTATE_LEFT,
    "turn_right": Action.ROTATE_RIGHT,
    "yaw_right": Action.ROTATE_RIGHT,
    "hover": Action.STOP,
    "halt": Action.STOP,
}
RANGE_SYNONYMS: dict[str, str] = {
    "close": "near",
    "close_range": "near",
    "medium": "mid",
    "middle": "mid",
    "mid_range": "mid",
    "distant": "far",
    "far_range": "far",
}
VIEW_KEY_ALIASES: dict[str, str] = {
    "match": "match_type",
    "role": "semantic_role",
    "band": "distance_band",
    "distance": "distance_band",
    "stop": "stop_ready",
    "stop_readiness": "stop_ready",
    "objects": "visible_objects",
    "scene": "scene_categories",
    "point": "target_point",
    "target_point_uv": "target_point",
    "box": "target_box",
    "bbox": "target_box",
    "target_box_uv": "target_box",
    "verification": "verification_cues_met",
}
_TRUE = frozenset({"true", "yes", "y", "1"})
_FALSE = frozenset({"false", "no", "n", "0", ""})
_MISSING = object()


def _norm_key(text: str) -> str:
    return _KEY_CHARS.sub("_", text.strip().lower())


# --------------------------------------------------------------------------------------------------
# Text -> first JSON object
# --------------------------------------------------------------------------------------------------


def strip_reasoning(text: str) -> str:
    """Drop ``<think>`` blocks, an unterminated one, anything before a stray ``</think>``, and fences."""
    text = _THINK_BLOCK.sub("", text)
    closes = list(_THINK_CLOSE.finditer(text))
    if closes:
        text = text[closes[-1].end() :]
    opened = _THINK_OPEN.search(text)
    if opened:
        text = text[: opened.start()]
    return _FENCE.sub("", text)


def _loads_object(candidate: str) -> dict[str, Any] | None:
    try:
        value = json.loads(candidate)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def _repair_truncated(s: str) -> dict[str, Any] | None:
    """Close a truncated object: try the text as it ends, then cut back to each earlier complete
    value (or just-opened container), latest first. A value cut inside a string is dropped."""
    closers: list[str] = []
    cuts: list[tuple[int, str]] = []
    in_str = escaped = False
    for i, ch in enumerate(s):
        if in_str:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_str = False
            continue
        if ch == '"':
            in_str = True
        elif ch in "{[":
            closers.append("}" if ch == "{" else "]")
            cuts.append((i + 1, "".join(reversed(closers))))
        elif ch in "}]":
            if not closers or closers[-1] != ch:
                return None
            closers.pop()
            if not closers:
                return _loads_object(_TRAILING_COMMA.sub(r"\1", s[: i + 1]))
            cuts.append((i + 1, "".join(reversed(closers))))
        elif ch == ",":
            cuts.append((i, "".join(reversed(closers))))
    candidates = [] if in_str else [s.rstrip().rstrip(",:") + "".join(reversed(closers))]
    candidates += [s[:cut] + tail for cut, tail in reversed(cuts)]
    for c in candidates:
        obj = _loads_object(_TRAILING_COMMA.sub(r"\1", c))
        if obj is not None:
            return obj
    return None


def first_json_object(text: str, max_starts: int) -> tuple[dict[str, Any] | None, bool]:
    """The first JSON object in a model answer and whether it had to be repaired.

    A complete object at any of the first ``max_starts`` opening braces wins over a repaired one
    (chatter such as "see {below}" may precede the answer); a repair yielding ``{}`` is skipped."""
    cleaned = strip_reasoning(text)
    starts = [m.start() for m in itertools.islice(_OPEN_BRACE.finditer(cleaned), max_starts)]
    decoder = json.JSONDecoder()
    for start in starts:
        try:
            value, _ = decoder.raw_decode(cleaned, start)
        except ValueError:
            continue
        if isinstance(value, dict) and value:
            return value, False
    for start in starts:
        repaired = _repair_truncated(cleaned[start:])
        if repaired:
            return repaired, True
    return None, False


# --------------------------------------------------------------------------------------------------
# Field readers: each returns a usable value and marks the record repaired when it had to guess
# --------------------------------------------------------------------------------------------------


class FieldReader:
    """Reads fields of one parsed object; ``repaired`` becomes True on any coercion or default."""

    def __init__(
        self, data: Mapping[str, Any], cfg: ParsingConfig, aliases: Mapping[str, str] | None = None
    ) -> None:
        self.cfg = cfg
        self.repaired = False
        self.known = 0
        self._data: dict[str, Any] = {}
        self._aliased: set[str] = set()
        aliases = aliases or {}
        for key, value in data.items():
            k = _norm_key(str(key))
            canonical = aliases.get(k, k)
            if canonical != key:
                self._aliased.add(canonical)
            self._data.setdefault(canonical, value)

    def raw(self, key: str) -> Any:
        if key not in self._data:
            self.repaired = True
            return _MISSING
        self.known += 1
        if key in self._aliased:
            self.repaired = True
        return self._data[key]

    def _fix(self, value: Any) -> Any:
        self.repaired = True
        return value

    def enum(self, key: str, enum: type[E], synonyms: Mapping[str, E], default: E) -> E:
        value = self.raw(key)
        if value is _MISSING:
            return default
        if not isinstance(value, str):
            return self._fix(default)
        if value in enum._value2member_map_:
            return enum(value)
        k = _norm_key(value)
        if k in enum._value2member_map_:
            return self._fix(enum(k))
        return self._fix(synonyms.get(k, default))

    def probability(self, key: str, default: float = 0.0) -> float:
        """A value in [0, 1]; percentages ("85%", 85) are divided by 100, anything else is the default."""
        value = self.raw(key)
        if value is _MISSING:
            return default
        if isinstance(value, str):
            text = value.strip()
            try:
                x = float(text.rstrip("%").strip())
            except ValueError:
                return self._fix(default)
            self.repaired = True
            if text.endswith("%"):
                return x / 100.0 if 0.0 <= x <= 100.0 else default
            value = x
        if isinstance(value, bool) or not isinstance(value, int | float):
            return self._fix(default)
        x = float(value)
        if 0.0 <= x <= 1.0:
            return x
        return self._fix(x / 100.0 if 1.0 < x <= 100.0 else default)

    def boolean(self, key: str, default: bool = False) -> bool:
        value = self.raw(key)
        if value is _MISSING:
            return default
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in _TRUE | _FALSE:
            return self._fix(value.strip().lower() in _TRUE)
        if isinstance(value, int | float) and value in (0, 1):
            return self._fix(bool(value))
        return self._fix(default)

    def _item(self, value: Any) -> str | None:
        if not isinstance(value, str):
            return None
        item = " ".join(value.split())[: self.cfg.max_item_chars]
        return item or None

    def strings(self, key: str) -> tuple[str, ...]:
        value = self.raw(key)
        if value is _MISSING:
            return ()
        if isinstance(value, str):
            self.repaired = True
            value = _LIST_SPLIT.split(value)
        if not isinstance(value, list | tuple):
            return self._fix(())
        if not all(isinstance(v, str) for v in value):
            self.repaired = True
        kept = dict.fromkeys(i for i in (self._item(v) for v in value) if i is not None)
        return tuple(kept)[: self.cfg.max_list_items]

    def text(self, key: str) -> str:
        value = self.raw(key)
        if value is _MISSING:
            return ""
        item = self._item(value)
        return item if item is not None else self._fix("")

    def _coords(self, value: Any, n: int, dict_keys: Sequence[tuple[str, ...]]) -> tuple[float, ...] | None:
        if value is _MISSING or value is None:
            return None
        if isinstance(value, Mapping):
            self.repaired = True
            lower = {_norm_key(str(k)): v for k, v in value.items()}
            keys = next((ks for ks in dict_keys if all(k in lower for k in ks)), None)
            value = [lower[k] for k in keys] if keys else None
        ok = (
            isinstance(value, list | tuple)
            and len(value) == n
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        )
        if not ok:
            return self._fix(None)
        xs = [float(v) for v in value]
        if min(xs) < 0.0:
            return self._fix(None)
        scale = next((s for s in self.cfg.coordinate_scales if max(xs) <= s), None)
        if scale is None:
            return self._fix(None)
        if scale != 1.0:
            self.repaired = True
        return tuple(x / scale for x in xs)

    def point(self, key: str) -> tuple[float, float] | None:
        c = self._coords(self.raw(key), 2, (("u", "v"), ("x", "y")))
        return None if c is None else (c[0], c[1])

    def box(self, key: str) -> tuple[float, float, float, float] | None:
        c = self._coords(self.raw(key), 4, (("u_min", "v_min", "u_max", "v_max"), ("x1", "y1", "x2", "y2")))
        if c is None:
            return None
        u0, v0, u1, v1 = c
        if u0 > u1 or v0 > v1:
            self.repaired = True
            u0, u1, v0, v1 = min(u0, u1), max(u0, u1), min(v0, v1), max(v0, v1)
        if u0 == u1 or v0 == v1:
            return self._fix(None)
        return u0, v0, u1, v1


# --------------------------------------------------------------------------------------------------
# The three answers
# --------------------------------------------------------------------------------------------------


def enforce_stop_safety(obs: ViewObservation) -> ViewObservation:
    """Stop readiness survives only on a parsed (OK / REPAIRED) target-specific observation."""
    if obs.stop_ready and not obs.can_support_stop:
        return replace(obs, stop_ready=False)
    return obs


def _read(
    text: str, cfg: ParsingConfig, aliases: Mapping[str, str] | None = None
) -> tuple[FieldReader | None, bool]:
    obj, repaired = first_json_object(text, cfg.max_object_starts)
    return (None, False) if obj is None else (FieldReader(obj, cfg, aliases), repaired)


def _status(reader: FieldReader, repaired: bool) -> ParseStatus:
    return ParseStatus.REPAIRED if repaired or reader.repaired else ParseStatus.OK


def parse_view(text: str, view: str, cfg: ParsingConfig) -> ViewObservation:
    """A per-view answer -> r_t^v for ``view``; anything unreadable is ``ViewObservation.empty``."""
    reader, repaired = _read(text, cfg, VIEW_KEY_ALIASES)
    if reader is None:
        return ViewObservation.empty(view, ParseStatus.FALLBACK)
    obs = ViewObservation(
        view=view,
        scene_categories=reader.strings("scene_categories"),
        visible_objects=reader.strings("visible_objects"),
        verification_cues_met=reader.strings("verification_cues_met"),
        match=reader.enum("match_type", MatchType, MATCH_SYNONYMS, MatchType.NONE),
        role=reader.enum("semantic_role", SemanticRole, ROLE_SYNONYMS, SemanticRole.AMBIGUOUS),
        confidence=reader.probability("confidence"),
        band=reader.enum("distance_band", DistanceBand, BAND_SYNONYMS, DistanceBand.UNKNOWN),
        target_point_uv=reader.point("target_point"),
        target_box_uv=reader.box("target_box"),
        stop_ready=reader.boolean("stop_ready"),
    )
    if reader.known == 0:
        return ViewObservation.empty(view, ParseStatus.FALLBACK)
    return enforce_stop_safety(replace(obs, parse_status=_status(reader, repaired)))


def _appearance(reader: FieldReader) -> dict[str, str]:
    value = reader.raw("appearance_by_range")
    if value is _MISSING:
        return {}
    if not isinstance(value, Mapping):
        reader.repaired = True
        return {}
    sub = FieldReader(
        {RANGE_SYNONYMS.get(_norm_key(str(k)), _norm_key(str(k))): v for k, v in value.items()}, reader.cfg
    )
    out = {r: sub.text(r) for r in RANGES}
    reader.repaired |= sub.repaired or len(value) != len(RANGES)
    return {r: t for r, t in out.items() if t}


def parse_cue(text: str, target_name: str, cfg: ParsingConfig) -> tuple[TargetCue, ParseStatus]:
    """A cue answer -> q for ``target_name``; unreadable gives the name-only cue (no priors)."""
    reader, repaired = _read(text, cfg)
    if reader is None:
        return TargetCue(target_name=target_name), ParseStatus.FALLBACK
    cue = TargetCue(
        target_name=target_name,
        discriminative_attributes=reader.strings("discriminative_attributes"),
        parts=reader.strings("parts"),
        appearance_by_range=_appearance(reader),
        supportive_contexts=reader.strings("supportive_contexts"),
        suppressive_contexts=reader.strings("suppressive_contexts"),
        confusers=reader.strings("confusers"),
        verification_cues=reader.strings("verification_cues"),
    )
    if reader.known == 0:
        return TargetCue(target_name=target_name), ParseStatus.FALLBACK
    return cue, _status(reader, repaired)


@dataclass(frozen=True, slots=True)
class ActionAnswer:
    """A planner answer: the action named (None when unreadable), the model's reason, the status."""

    action: Action | None
    reason: str
    status: ParseStatus


def parse_action(text: str, cfg: ParsingConfig, max_reason_chars: int) -> ActionAnswer:
    """``{"action": ..., "reason": ...}`` -> the action named (feasibility is the caller's check)."""
    reader, repaired = _read(text, cfg)
    if reader is None:
        return ActionAnswer(None, "", ParseStatus.FALLBACK)
    value = reader.raw("action")
    reason_value = reader.raw("reason")
    reason = " ".join(reason_value.split())[:max_reason_chars] if isinstance(reason_value, str) else ""
    action = _action(value) if isinstance(value, str) else None
    if action is None:
        return ActionAnswer(None, reason, ParseStatus.FALLBACK)
    fixed = repaired or reader.repaired or str(action) != value or not isinstance(reason_value, str)
    return ActionAnswer(action, reason, ParseStatus.REPAIRED if fixed else ParseStatus.OK)


def _action(value: str) -> Action | None:
    k = _norm_key(value)
    if k in Action._value2member_map_:
        return Action(k)
    return ACTION_SYNONYMS.get(k)
