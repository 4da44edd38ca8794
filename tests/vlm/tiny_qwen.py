"""Build a tiny randomly initialised Qwen3-VL (or Qwen2.5-VL) checkpoint offline.

A byte-level BPE tokenizer is trained with ``tokenizers`` on local text (the project's own prompts,
schemas and example answers) and wrapped as transformers' Qwen2 tokenizer with Qwen's special tokens;
the model is a real Qwen-VL architecture shrunk to a few hundred thousand parameters. Everything is
written with ``save_pretrained`` so the backend loads it exactly as it loads a real checkpoint.

Run as a script to build one: ``python tests/vlm/tiny_qwen.py OUT_DIR [qwen3_vl|qwen2_5_vl]``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Literal

import torch
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
from transformers import (
    GenerationConfig,
    Qwen2_5_VLConfig,
    Qwen2_5_VLForConditionalGeneration,
    Qwen2Tokenizer,
    Qwen3VLConfig,
    Qwen3VLForConditionalGeneration,
)
from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import Qwen2VLImageProcessorPil

from companion.perception.backends.config import VlmConfig
from companion.perception.backends.prompts import cue_request, view_request
from companion.planning.config import DistanceBands
from companion.testing import render_viewset
from companion.types import Pose, SizeClass, TargetSpec

Family = Literal["qwen3_vl", "qwen2_5_vl"]

SPECIAL_TOKENS = (
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|image_pad|>",
    "<|video_pad|>",
    "<think>",
    "</think>",
)
VOCAB_SIZE = 1024
HIDDEN = 64
VISION_HIDDEN = 32
MERGE = 2
PATCH = {"qwen3_vl": 16, "qwen2_5_vl": 14}


def training_text() -> list[str]:
    """Local text for the tokenizer: the two prompts, their schemas, and example answers."""
    target = TargetSpec("FireHydrant", SizeClass.SMALL, "a small red fire hydrant next to a sidewalk")
    views = render_viewset(Pose(0.0, 0.0, -10.0, 0.0), size=32)
    cfg, bands = VlmConfig(), DistanceBands()
    requests = [
        cue_request(target, views, cfg, bands),
        view_request(views["front"], target, None, cfg, bands),
    ]
    answer = {
        "scene_categories": ["road", "sidewalk"],
        "visible_objects": ["hydrant", "car"],
        "verification_cues_met": ["red body"],
        "match_type": "strong_semantic",
        "semantic_role": "canonical_target",
        "confidence": 0.7,
        "distance_band": "near",
        "target_point": [0.5, 0.6],
        "target_box": None,
        "stop_ready": False,
    }
    lines: list[str] = []
    for r in requests:
        lines += [r.system, *r.user.splitlines(), json.dumps(r.schema)]
    return [*lines, json.dumps(answer), json.dumps({"action": "forward", "reason": "open area ahead"})]


def build_tokenizer() -> Qwen2Tokenizer:
    bpe = Tokenizer(models.BPE())
    bpe.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    bpe.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=VOCAB_SIZE,
        special_tokens=list(SPECIAL_TOKENS),
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    bpe.train_from_iterator(training_text(), trainer)
    state = json.loads(bpe.to_str())
    merges = [tuple(m) if isinstance(m, list) else tuple(m.split(" ")) for m in state["model"]["merges"]]
    tok = Qwen2Tokenizer(vocab=state["model"]["vocab"], merges=merges)  # type: ignore[arg-type]  # pairs work
    tok.add_special_tokens({"additional_special_tokens": list(SPECIAL_TOKENS[1:])})
    return tok


def _config(family: Family, tok: Qwen2Tokenizer) -> Qwen3VLConfig | Qwen2_5_VLConfig:
    ids = {t: tok.convert_tokens_to_ids(t) for t in SPECIAL_TOKENS}
    tokens: dict[str, Any] = dict(
        image_token_id=ids["<|image_pad|>"],
        video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"],
        vision_end_token_id=ids["<|vision_end|>"],
    )
    heads, head_dim = 4, HIDDEN // 4
    # The multimodal rotary sections (temporal, height, width) split head_dim / 2 frequencies.
    rope = {"rope_type": "default", "rope_theta": 10000.0, "mrope_section": [2, 3, 3]}
    text = dict(
        vocab_size=len(tok),
        hidden_size=HIDDEN,
        intermediate_size=2 * HIDDEN,
        num_hidden_layers=2,
        num_attention_heads=heads,
        num_key_value_heads=2,
        max_position_embeddings=4096,
    )
    vision = dict(
        depth=1,
        hidden_size=VISION_HIDDEN,
        intermediate_size=2 * VISION_HIDDEN,
        num_heads=2,
        patch_size=PATCH[family],
        spatial_merge_size=MERGE,
        temporal_patch_size=2,
        out_hidden_size=HIDDEN,
    )
    if family == "qwen3_vl":
        return Qwen3VLConfig(
            text_config={
                **text,
                "head_dim": head_dim,
                "rope_parameters": {**rope, "mrope_interleaved": True},
            },
            vision_config={**vision, "num_position_embeddings": 64, "deepstack_visual_indexes": [0]},
            **tokens,
        )
    im_end = tok.convert_tokens_to_ids("<|im_end|>")
    return Qwen2_5_VLConfig(
        text_config={**text, "rope_parameters": rope, "bos_token_id": None, "eos_token_id": im_end},
        vision_config={**vision, "window_size": PATCH[family] * MERGE * 2, "fullatt_block_indexes": [0]},
        **tokens,
    )


def build_tiny_qwen_vl(out_dir: Path, family: Family = "qwen3_vl", seed: int = 0) -> Path:
    """Write tokenizer, image processor, config, weights and generation config to ``out_dir``."""
    tok = build_tokenizer()
    cfg = _config(family, tok)
    torch.manual_seed(seed)
    model: Qwen3VLForConditionalGeneration | Qwen2_5_VLForConditionalGeneration
    if isinstance(cfg, Qwen3VLConfig):
        model = Qwen3VLForConditionalGeneration(cfg).eval()
    else:
        model = Qwen2_5_VLForConditionalGeneration(cfg).eval()
    model.generation_config = GenerationConfig(
        eos_token_id=[tok.convert_tokens_to_ids("<|im_end|>"), tok.convert_tokens_to_ids("<|endoftext|>")],
        pad_token_id=tok.convert_tokens_to_ids("<|endoftext|>"),
        do_sample=True,  # as real Qwen checkpoints ship; the backend overrides it with greedy decoding
        temperature=0.7,
    )
    factor = PATCH[family] * MERGE
    image_processor = Qwen2VLImageProcessorPil(
        patch_size=PATCH[family],
        merge_size=MERGE,
        temporal_patch_size=2,
        min_pixels=factor * factor,
        max_pixels=(4 * factor) ** 2,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(out_dir)
    tok.save_pretrained(out_dir)
    image_processor.save_pretrained(out_dir)
    return out_dir


def parameter_count(path: Path) -> int:
    from transformers import AutoModelForImageTextToText

    model = AutoModelForImageTextToText.from_pretrained(path, local_files_only=True)
    return sum(p.numel() for p in model.parameters())


if __name__ == "__main__":
    out = build_tiny_qwen_vl(Path(sys.argv[1]), sys.argv[2] if len(sys.argv) > 2 else "qwen3_vl")  # type: ignore[arg-type]
    print(f"{out}: {parameter_count(out)} parameters")
