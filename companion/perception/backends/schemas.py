"""Strict JSON schemas of the model outputs, for constrained decoding on the server.

Strict in OpenAI's sense: every property required, no additional properties, optional values as a
``null`` alternative. Only keywords that vLLM (xgrammar / guidance), llama.cpp's grammar converter
and Ollama all read are used. The property order is the order the model writes: what it sees first,
its judgement after, so that the judgement is conditioned on the description.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import StrEnum
from typing import Any

from companion.types import Action, DistanceBand, MatchType, SemanticRole

CUE_SCHEMA_NAME = "target_cue"
VIEW_SCHEMA_NAME = "view_observation"
PLAN_SCHEMA_NAME = "planner_action"

RANGES: tuple[str, ...] = ("near", "mid", "far")
"""Keys of the cue's range-dependent appearance (the distance bands a target can be seen in)."""


def _strings(max_items: int) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "string"}, "maxItems": max_items}


def _enum(values: Iterable[StrEnum]) -> dict[str, Any]:
    return {"type": "string", "enum": [str(v) for v in values]}


def _nullable_unit_array(n: int) -> dict[str, Any]:
    unit = {"type": "number", "minimum": 0.0, "maximum": 1.0}
    return {"anyOf": [{"type": "array", "items": unit, "minItems": n, "maxItems": n}, {"type": "null"}]}


def _object(properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


def cue_schema(max_items: int) -> dict[str, Any]:
    """Output of the episode-level cue prompt: the fields of ``TargetCue`` but the name."""
    return _object(
        {
            "discriminative_attributes": _strings(max_items),
            "parts": _strings(max_items),
            "appearance_by_range": _object({r: {"type": "string"} for r in RANGES}),
            "supportive_contexts": _strings(max_items),
            "suppressive_contexts": _strings(max_items),
            "confusers": _strings(max_items),
            "verification_cues": _strings(max_items),
        }
    )


def view_schema(max_items: int) -> dict[str, Any]:
    """Output of the per-view prompt: r_t^v (`eq:semantic_observation`) and what the view shows."""
    return _object(
        {
            "scene_categories": _strings(max_items),
            "visible_objects": _strings(max_items),
            "verification_cues_met": _strings(max_items),
            "match_type": _enum(MatchType),
            "semantic_role": _enum(SemanticRole),
            "confidence": {"type": "number", "minimum": 0.0, "maximum": 1.0},
            "distance_band": _enum(DistanceBand),
            "target_point": _nullable_unit_array(2),
            "target_box": _nullable_unit_array(4),
            "stop_ready": {"type": "boolean"},
        }
    )


def plan_schema(actions: Iterable[Action]) -> dict[str, Any]:
    """Output of the planner prompt: one of ``actions`` and a one-sentence reason."""
    return _object({"action": _enum(actions), "reason": {"type": "string"}})


def response_format(name: str, schema: dict[str, Any]) -> dict[str, Any]:
    """The ``response_format`` that vLLM, Ollama and llama.cpp all read (llama.cpp only from
    ``json_schema.schema``)."""
    return {"type": "json_schema", "json_schema": {"name": name, "schema": schema, "strict": True}}
