"""The one call every model backend offers: a system text, a user turn of texts and images, a JSON
schema for the answer, a completion budget -> the answer text and its token use.

Transport failures raise ``ChatError``; ``complete_with_retries`` bounds every attempt with a
timeout, retries the retryable ones with capped exponential backoff and says how it went.
"""

from __future__ import annotations

import asyncio
import base64
import time
from dataclasses import dataclass
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from companion.perception.backends.config import ChatModelConfig
from companion.types import ParseStatus

RgbImage = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class ImagePart:
    """An image in the user turn, with the label that precedes it (e.g. "front view")."""

    label: str
    rgb: RgbImage


@dataclass(frozen=True, slots=True)
class ChatRequest:
    """A single-turn multimodal request with a strict output schema."""

    system: str
    images: tuple[ImagePart, ...]
    user: str
    schema_name: str
    schema: dict[str, Any]
    max_tokens: int


@dataclass(frozen=True, slots=True)
class ChatReply:
    text: str
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    finish_reason: str | None = None


class ChatError(Exception):
    """A request that produced no answer text. ``status`` is TIMEOUT or ERROR."""

    def __init__(self, message: str, status: ParseStatus, retryable: bool) -> None:
        super().__init__(message)
        self.status = status
        self.retryable = retryable


class ChatModel(Protocol):
    """A vision-language model behind any transport."""

    async def complete(self, request: ChatRequest) -> ChatReply: ...

    async def aclose(self) -> None: ...


def fit_image(rgb: RgbImage, max_side_px: int) -> RgbImage:
    """Downscale (area filter) so the longer side is at most ``max_side_px``; never upscale."""
    h, w = rgb.shape[:2]
    scale = max_side_px / max(h, w)
    if scale >= 1.0:
        return np.ascontiguousarray(rgb)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return np.asarray(cv2.resize(rgb, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)


def jpeg_data_url(rgb: RgbImage, quality: int) -> str:
    """RGB array -> ``data:image/jpeg;base64,...``."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"JPEG encoding failed for an image of shape {rgb.shape}")
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


@dataclass(frozen=True, slots=True)
class Outcome:
    """What ``complete_with_retries`` got: a reply, or the status and error of the last attempt."""

    reply: ChatReply | None
    status: ParseStatus
    attempts: int
    latency_s: float
    error: str | None = None


async def complete_with_retries(model: ChatModel, request: ChatRequest, cfg: ChatModelConfig) -> Outcome:
    """Up to ``1 + max_retries`` attempts, each bounded by ``timeout_s``; raises only on cancellation."""
    t0 = time.perf_counter()
    last = ChatError("no attempt made", ParseStatus.ERROR, retryable=False)
    attempts = 0
    for attempt in range(cfg.max_retries + 1):
        attempts = attempt + 1
        try:
            async with asyncio.timeout(cfg.timeout_s):
                reply = await model.complete(request)
            return Outcome(reply, ParseStatus.OK, attempts, time.perf_counter() - t0)
        except TimeoutError:
            last = ChatError(f"no answer within {cfg.timeout_s:.1f} s", ParseStatus.TIMEOUT, retryable=True)
        except ChatError as err:
            last = err
        except Exception as err:  # a model-side bug (bad input, OOM) is a failed call, not a crash
            last = ChatError(repr(err), ParseStatus.ERROR, retryable=False)
        if not last.retryable or attempt == cfg.max_retries:
            break
        await asyncio.sleep(cfg.backoff_s(attempt))
    return Outcome(None, last.status, attempts, time.perf_counter() - t0, str(last))
