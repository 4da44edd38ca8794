"""Vision-language model backends behind ``PerceptionBackend`` (`sec:c2`, `fig:prompt_structure`).

``make_perception_backend(VlmConfig(...))`` gives an OpenAI-compatible HTTP client (vLLM, Ollama,
llama.cpp) or an in-process transformers model; both answer through the same prompts, schemas and
lenient parser. httpx, torch and transformers are imported only by the backend that needs them.
"""

from companion.perception.backends.backend import VlmPerceptionBackend
from companion.perception.backends.chat import ChatModel, ChatReply, ChatRequest, ImagePart
from companion.perception.backends.config import ChatModelConfig, ParsingConfig, PromptConfig, VlmConfig
from companion.perception.backends.factory import make_chat_model, make_perception_backend
from companion.perception.backends.stats import CallRecord, CallStats

__all__ = [
    "CallRecord",
    "CallStats",
    "ChatModel",
    "ChatModelConfig",
    "ChatReply",
    "ChatRequest",
    "ImagePart",
    "ParsingConfig",
    "PromptConfig",
    "VlmConfig",
    "VlmPerceptionBackend",
    "make_chat_model",
    "make_perception_backend",
]
