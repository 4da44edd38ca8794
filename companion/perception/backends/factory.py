"""Backend selection by config; the optional dependencies are imported only when chosen."""

from __future__ import annotations

from companion.perception.backends.backend import VlmPerceptionBackend
from companion.perception.backends.chat import ChatModel
from companion.perception.backends.config import ChatModelConfig, VlmConfig
from companion.perception.backends.stats import CallStats
from companion.planning.config import DistanceBands


def make_chat_model(cfg: ChatModelConfig) -> ChatModel:
    """An OpenAI-compatible HTTP client (needs httpx) or an in-process model (torch, transformers)."""
    if cfg.backend == "openai":
        from companion.perception.backends.openai_http import OpenAIChatModel

        return OpenAIChatModel(cfg)
    from companion.perception.backends.transformers_backend import TransformersChatModel

    return TransformersChatModel(cfg)


def make_perception_backend(
    cfg: VlmConfig,
    bands: DistanceBands | None = None,
    stats: CallStats | None = None,
    chat: ChatModel | None = None,
) -> VlmPerceptionBackend:
    """The perception backend of ``cfg``; pass ``chat`` to share an already loaded model."""
    return VlmPerceptionBackend(chat or make_chat_model(cfg.chat), cfg, bands, stats)
