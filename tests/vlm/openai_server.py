"""A scripted OpenAI-compatible chat-completions server for tests (http.server, 127.0.0.1, any port).

Every request is checked against the contract the real servers (vLLM, Ollama, llama.cpp) need and
recorded; the replies come from a script (one per request, then the default), each with an HTTP
status, the message content, an optional delay and an optional raw body.
"""

from __future__ import annotations

import base64
import json
import threading
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import cv2
import numpy as np

DATA_URL_PREFIX = "data:image/jpeg;base64,"
POLL_S = 0.02
"""How often serve_forever looks for a shutdown request (its default 0.5 s would slow every test)."""


@dataclass(frozen=True)
class Reply:
    content: str | None = None
    status: int = 200
    delay_s: float = 0.0
    raw_body: bytes | None = None
    usage: dict[str, int] | None = field(
        default_factory=lambda: {"prompt_tokens": 321, "completion_tokens": 45}
    )


def decode_image(url: str) -> np.ndarray | None:
    if not url.startswith(DATA_URL_PREFIX):
        return None
    buf = np.frombuffer(base64.b64decode(url[len(DATA_URL_PREFIX) :], validate=True), dtype=np.uint8)
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


def contract_violations(body: Any, model: str) -> list[str]:
    """What is wrong with a chat-completions request body (empty when it meets the contract)."""
    out: list[str] = []
    if not isinstance(body, dict):
        return ["body is not a JSON object"]
    if body.get("model") != model:
        out.append(f"model {body.get('model')!r} != {model!r}")
    if "temperature" not in body or body["temperature"] != 0:
        out.append("temperature 0 not sent explicitly")
    if not isinstance(body.get("max_tokens"), int) or body["max_tokens"] <= 0:
        out.append("max_tokens missing")
    messages = body.get("messages")
    if not isinstance(messages, list) or [m.get("role") for m in messages] != ["system", "user"]:
        return [*out, "messages must be [system, user]"]
    if not isinstance(messages[0].get("content"), str):
        out.append("system content is not text")
    parts = messages[1].get("content")
    if not isinstance(parts, list) or not parts:
        return [*out, "user content must be a list of parts"]
    for p in parts:
        if p.get("type") == "image_url":
            if decode_image(p.get("image_url", {}).get("url", "")) is None:
                out.append("an image is not a decodable base64 JPEG data URL")
        elif p.get("type") != "text" or not isinstance(p.get("text"), str):
            out.append(f"unexpected user part {p!r:.80}")
    rf = body.get("response_format")
    js = rf.get("json_schema") if isinstance(rf, dict) else None
    if not isinstance(rf, dict) or rf.get("type") != "json_schema" or not isinstance(js, dict):
        return [*out, "response_format.type must be json_schema with a json_schema object"]
    if not isinstance(js.get("name"), str) or js.get("strict") is not True:
        out.append("json_schema needs a name and strict: true")
    schema = js.get("schema")
    if not isinstance(schema, dict) or schema.get("type") != "object":
        out.append("schema must sit at response_format.json_schema.schema")
    return out


def images_of(body: dict[str, Any]) -> list[np.ndarray | None]:
    parts = body["messages"][1]["content"]
    return [decode_image(p["image_url"]["url"]) for p in parts if p.get("type") == "image_url"]


def texts_of(body: dict[str, Any]) -> str:
    parts = body["messages"][1]["content"]
    return "\n".join(p["text"] for p in parts if p.get("type") == "text")


class ScriptedServer:
    """Context manager: ``with ScriptedServer(model, [Reply(...), ...]) as s: s.url ...``."""

    def __init__(self, model: str, script: Iterable[Reply] = (), default: Reply | None = None) -> None:
        self.model = model
        self.script: deque[Reply] = deque(script)
        self.default = default or Reply(content="{}")
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self.violations: list[str] = []
        self.in_flight = 0
        self.max_in_flight = 0
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:  # keep test output clean
                pass

            def do_POST(self) -> None:
                server._handle(self)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(POLL_S,), daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"

    def __enter__(self) -> ScriptedServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join()

    def _handle(self, h: BaseHTTPRequestHandler) -> None:
        with self._lock:
            self.in_flight += 1
            self.max_in_flight = max(self.max_in_flight, self.in_flight)
            reply = self.script.popleft() if self.script else self.default
        try:
            raw = h.rfile.read(int(h.headers.get("Content-Length", "0")))
            body = json.loads(raw)
            with self._lock:
                self.requests.append(body)
                self.headers.append(dict(h.headers))
                self.violations += contract_violations(body, self.model)
            if h.path != "/v1/chat/completions":
                self.violations.append(f"path {h.path}")
            time.sleep(reply.delay_s)
            payload = reply.raw_body
            if payload is None:
                message = {"role": "assistant", "content": reply.content}
                data: dict[str, Any] = {
                    "choices": [{"index": 0, "message": message, "finish_reason": "stop"}]
                }
                if reply.usage is not None:
                    data["usage"] = reply.usage
                payload = json.dumps(data).encode()
            h.send_response(reply.status)
            h.send_header("Content-Type", "application/json")
            h.send_header("Content-Length", str(len(payload)))
            h.end_headers()
            h.wfile.write(payload)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up (a timeout test): nothing to answer
        finally:
            with self._lock:
                self.in_flight -= 1
