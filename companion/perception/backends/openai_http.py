"""A thin OpenAI-compatible chat-completions client (vLLM, Ollama, llama.cpp server) on httpx.

The request carries what all three servers read: base64 JPEG data-URL images, an explicit
``temperature``, ``max_tokens`` and ``response_format = {"type": "json_schema", "json_schema":
{"name", "schema", "strict"}}``. One ``httpx.AsyncClient`` per instance, created on first use in the
event loop that uses it.
"""

from __future__ import annotations

import os
from typing import Any

import httpx

from companion.perception.backends.chat import ChatError, ChatReply, ChatRequest, jpeg_data_url
from companion.perception.backends.config import ChatModelConfig
from companion.perception.backends.schemas import response_format
from companion.types import ParseStatus

RETRYABLE_HTTP = frozenset({408, 409, 429})
"""Besides 5xx: request timeout, conflict and rate limiting are worth another attempt."""


def chat_body(request: ChatRequest, cfg: ChatModelConfig) -> dict[str, Any]:
    """The chat-completions JSON body of ``request``."""
    content: list[dict[str, Any]] = []
    for part in request.images:
        content.append({"type": "text", "text": part.label})
        content.append({"type": "image_url", "image_url": {"url": jpeg_data_url(part.rgb, cfg.jpeg_quality)}})
    content.append({"type": "text", "text": request.user})
    body: dict[str, Any] = {
        **cfg.extra_body,
        "model": cfg.model,
        "messages": [
            {"role": "system", "content": request.system},
            {"role": "user", "content": content},
        ],
        "temperature": cfg.temperature,
        "max_tokens": request.max_tokens,
        "stream": False,
    }
    if cfg.structured_output:
        body["response_format"] = response_format(request.schema_name, request.schema)
    return body


def reply_from_json(data: Any) -> ChatReply:
    """The first choice's text and the usage of a chat-completions response."""
    try:
        choice = data["choices"][0]
        content = choice["message"].get("content")
    except (KeyError, IndexError, TypeError, AttributeError):
        raise ChatError("response has no choices[0].message", ParseStatus.ERROR, retryable=False) from None
    if isinstance(content, list):  # content parts
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    usage = data.get("usage") if isinstance(data.get("usage"), dict) else {}
    return ChatReply(
        text=content if isinstance(content, str) else "",
        prompt_tokens=_int_or_none(usage.get("prompt_tokens")),
        completion_tokens=_int_or_none(usage.get("completion_tokens")),
        finish_reason=choice.get("finish_reason") if isinstance(choice.get("finish_reason"), str) else None,
    )


def _int_or_none(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


class OpenAIChatModel:
    """``ChatModel`` over an OpenAI-compatible server."""

    def __init__(self, cfg: ChatModelConfig) -> None:
        self.cfg = cfg
        self.url = cfg.endpoint.rstrip("/") + "/chat/completions"
        self._client: httpx.AsyncClient | None = None
        token = os.environ.get(cfg.api_key_env) if cfg.api_key_env else None
        self._headers = {"Authorization": f"Bearer {token}"} if token else {}

    def _http(self) -> httpx.AsyncClient:
        if self._client is None:
            self._client = httpx.AsyncClient(
                timeout=httpx.Timeout(self.cfg.timeout_s),
                headers=self._headers,
            )
        return self._client

    async def complete(self, request: ChatRequest) -> ChatReply:
        body = chat_body(request, self.cfg)
        try:
            response = await self._http().post(self.url, json=body)
        except httpx.TimeoutException as err:
            raise ChatError(f"timeout: {err!r}", ParseStatus.TIMEOUT, retryable=True) from None
        except httpx.TransportError as err:
            raise ChatError(f"transport: {err!r}", ParseStatus.ERROR, retryable=True) from None
        if response.status_code != httpx.codes.OK:
            retryable = response.status_code >= 500 or response.status_code in RETRYABLE_HTTP
            raise ChatError(
                f"HTTP {response.status_code}: {response.text[:200]}", ParseStatus.ERROR, retryable
            )
        try:
            data = response.json()
        except ValueError:
            raise ChatError("response is not JSON", ParseStatus.ERROR, retryable=False) from None
        return reply_from_json(data)

    async def aclose(self) -> None:
        if self._client is not None:
            await self._client.aclose()
            self._client = None
