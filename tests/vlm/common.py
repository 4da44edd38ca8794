"""Shared fixtures of the VLM tests: a target, rendered views, answers, fast-failing configs."""

from __future__ import annotations

import json
from typing import Any

from companion.perception.backends.config import ChatModelConfig, VlmConfig
from companion.testing import Box, render_frame, render_viewset
from companion.types import CameraFrame, Pose, SizeClass, TargetSpec, ViewSet

MODEL = "test/qwen-vl"
TARGET = TargetSpec("FireHydrant", SizeClass.SMALL, "a small red fire hydrant next to a sidewalk")
POSE = Pose(0.0, 0.0, -10.0, 0.0)
BOXES = (Box(12.0, 0.0, 0.3, 0.3, 0.0, 1.0, (200, 30, 30)),)
FRAME_PX = 64

GOOD_VIEW: dict[str, Any] = {
    "scene_categories": ["road", "sidewalk"],
    "visible_objects": ["fire hydrant", "curb"],
    "verification_cues_met": ["red body", "side nozzles"],
    "match_type": "exact",
    "semantic_role": "canonical_target",
    "confidence": 0.9,
    "distance_band": "near",
    "target_point": [0.5, 0.7],
    "target_box": [0.45, 0.6, 0.55, 0.8],
    "stop_ready": True,
}
GOOD_CUE: dict[str, Any] = {
    "discriminative_attributes": ["red paint", "short cylinder"],
    "parts": ["body", "cap", "nozzles"],
    "appearance_by_range": {"near": "red cylinder with nozzles", "mid": "small red post", "far": "red dot"},
    "supportive_contexts": ["sidewalk", "street"],
    "suppressive_contexts": ["forest", "lake"],
    "confusers": ["red bollard", "mailbox"],
    "verification_cues": ["red body", "side nozzles"],
}


def good_view_text(**changes: Any) -> str:
    return json.dumps({**GOOD_VIEW, **changes})


def frame(view: str = "front") -> CameraFrame:
    return render_frame(POSE, view, BOXES, size=FRAME_PX)


def viewset() -> ViewSet:
    return render_viewset(POSE, BOXES, size=FRAME_PX)


def http_config(endpoint: str, **chat: Any) -> VlmConfig:
    """An HTTP backend config that fails fast (short timeouts and backoffs)."""
    base: dict[str, Any] = dict(
        backend="openai",
        endpoint=endpoint,
        model=MODEL,
        timeout_s=3.0,
        max_retries=1,
        retry_backoff_s=0.01,
        retry_backoff_max_s=0.02,
    )
    return VlmConfig(chat=ChatModelConfig(**{**base, **chat}))
