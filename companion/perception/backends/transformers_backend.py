"""In-process Qwen3-VL / Qwen2.5-VL through transformers, from a local checkpoint only.

The Qwen-VL processors of transformers insist on a video processor, which needs torchvision (it
does not import with the CPU torch wheel). ``ImageOnlyProcessor`` does the image part from the
checkpoint's own tokenizer and image processor: one ``<|image_pad|>`` per merged patch, and the
``mm_token_type_ids`` that the model's multimodal rotary positions need. The prompt is Qwen's ChatML
with the vision markers of its chat template.

One model instance serves every caller: generation runs in a worker thread (the event loop is never
blocked) under a lock, bounded by ``max_time`` and a bounded wait for the lock.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from transformers import (
    AutoImageProcessor,
    AutoModelForImageTextToText,
    AutoTokenizer,
    GenerationConfig,
)

from companion.perception.backends.chat import ChatError, ChatReply, ChatRequest, RgbImage
from companion.perception.backends.config import ChatModelConfig
from companion.types import ParseStatus

IMAGE_TOKEN = "<|image_pad|>"
VISION_START = "<|vision_start|>"
VISION_END = "<|vision_end|>"
TURN_START = "<|im_start|>"
TURN_END = "<|im_end|>"
JSON_PREFILL = "{"


def chatml_prompt(request: ChatRequest, prefill: str) -> str:
    """Qwen-VL ChatML: system turn, user turn with one vision block per image, open assistant turn."""
    images = "".join(f"{p.label}\n{VISION_START}{IMAGE_TOKEN}{VISION_END}\n" for p in request.images)
    return (
        f"{TURN_START}system\n{request.system}{TURN_END}\n"
        f"{TURN_START}user\n{images}{request.user}{TURN_END}\n"
        f"{TURN_START}assistant\n{prefill}"
    )


class ImageOnlyProcessor:
    """Text + images -> model inputs for Qwen-VL checkpoints, without a video processor."""

    def __init__(self, tokenizer: Any, image_processor: Any) -> None:
        self.tokenizer = tokenizer
        self.image_processor = image_processor
        self.image_token_id = int(tokenizer.convert_tokens_to_ids(IMAGE_TOKEN))
        self.merge_size = int(image_processor.merge_size)

    def __call__(self, prompt: str, images: Sequence[RgbImage]) -> dict[str, torch.Tensor]:
        pieces = prompt.split(IMAGE_TOKEN)
        if len(pieces) != len(images) + 1:
            raise ValueError(f"prompt has {len(pieces) - 1} image tokens for {len(images)} images")
        features: dict[str, torch.Tensor] = {}
        counts: list[int] = []
        if images:
            out = self.image_processor(images=[np.asarray(i) for i in images], return_tensors="pt")
            features = {"pixel_values": out["pixel_values"], "image_grid_thw": out["image_grid_thw"]}
            counts = [int(g.prod()) // self.merge_size**2 for g in out["image_grid_thw"]]
        text = pieces[0] + "".join(IMAGE_TOKEN * n + p for n, p in zip(counts, pieces[1:], strict=True))
        enc = self.tokenizer(text, return_tensors="pt", add_special_tokens=False)
        ids = enc["input_ids"]
        return {
            "input_ids": ids,
            "attention_mask": enc["attention_mask"],
            "mm_token_type_ids": (ids == self.image_token_id).to(torch.int64),
            **features,
        }


class TransformersChatModel:
    """``ChatModel`` on a local Qwen-VL checkpoint loaded with ``local_files_only=True``."""

    def __init__(self, cfg: ChatModelConfig) -> None:
        path = Path(cfg.model)
        if not path.is_dir():
            raise FileNotFoundError(f"{path}: no such checkpoint directory (models are never downloaded)")
        if cfg.torch_threads is not None:
            torch.set_num_threads(cfg.torch_threads)
        self.cfg = cfg
        dtype: Any = "auto" if cfg.dtype == "auto" else getattr(torch, cfg.dtype)
        # Any: transformers' decorated and overloaded methods defeat mypy's view of these objects.
        self.model = cast(
            Any, AutoModelForImageTextToText.from_pretrained(path, local_files_only=True, dtype=dtype)
        )
        self.model.to(cfg.device).eval()
        self.tokenizer = cast(Any, AutoTokenizer.from_pretrained(path, local_files_only=True))
        self.processor = ImageOnlyProcessor(
            self.tokenizer, AutoImageProcessor.from_pretrained(path, local_files_only=True)
        )
        eos = self.model.generation_config.eos_token_id
        eos_ids = {int(e) for e in (eos if isinstance(eos, list) else [eos]) if e is not None}
        eos_ids.add(int(self.tokenizer.convert_tokens_to_ids(TURN_END)))
        self.eos_token_ids = sorted(eos_ids)
        pad = self.tokenizer.pad_token_id
        self.pad_token_id = int(pad) if pad is not None else self.eos_token_ids[0]
        # Decoding is ours to set (greedy at temperature 0): drop the checkpoint's sampling defaults,
        # which generate() would otherwise merge into every call.
        self.model.generation_config = GenerationConfig(
            eos_token_id=self.eos_token_ids, pad_token_id=self.pad_token_id
        )
        self.prefill = JSON_PREFILL if cfg.prefill_json else ""
        self._lock = threading.Lock()

    def _generation_config(self, max_tokens: int) -> GenerationConfig:
        sample = self.cfg.temperature > 0
        return GenerationConfig(
            max_new_tokens=max_tokens,
            do_sample=sample,
            temperature=self.cfg.temperature if sample else None,
            max_time=self.cfg.timeout_s,
        )

    def generate(self, request: ChatRequest) -> ChatReply:
        """Blocking generation (call from a worker thread)."""
        inputs = self.processor(chatml_prompt(request, self.prefill), [p.rgb for p in request.images])
        if not self._lock.acquire(timeout=self.cfg.timeout_s):
            raise ChatError(f"model busy for {self.cfg.timeout_s:.1f} s", ParseStatus.TIMEOUT, retryable=True)
        try:
            with torch.inference_mode():
                out = self.model.generate(
                    **{k: v.to(self.cfg.device) for k, v in inputs.items()},
                    generation_config=self._generation_config(request.max_tokens),
                )
        finally:
            self._lock.release()
        n_prompt = int(inputs["input_ids"].shape[1])
        new = out[0, n_prompt:].tolist()
        end = next((i for i, t in enumerate(new) if t in self.eos_token_ids), None)
        generated = new if end is None else new[: end + 1]
        return ChatReply(
            text=self.prefill + self.tokenizer.decode(generated, skip_special_tokens=True),
            prompt_tokens=n_prompt,
            completion_tokens=len(generated),
            finish_reason="length" if end is None else "stop",
        )

    async def complete(self, request: ChatRequest) -> ChatReply:
        return await asyncio.to_thread(self.generate, request)

    async def aclose(self) -> None:
        """Nothing to release: the weights live as long as the instance."""
