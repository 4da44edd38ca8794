"""A minimal HTTP client for the ground-station tests (the server speaks one request per connection)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any
from urllib.parse import urlsplit


async def request(
    url: str, method: str = "GET", headers: dict[str, str] | None = None, body: bytes = b""
) -> tuple[int, dict[str, str], bytes]:
    u = urlsplit(url)
    reader, writer = await asyncio.open_connection(u.hostname, u.port)
    head = [f"{method} {u.path or '/'} HTTP/1.1", f"Host: {u.netloc}", f"Content-Length: {len(body)}"]
    head += [f"{k}: {v}" for k, v in (headers or {}).items()]
    writer.write(("\r\n".join(head) + "\r\n\r\n").encode() + body)
    await writer.drain()
    raw = await reader.read()
    writer.close()
    status_line, _, rest = raw.partition(b"\r\n")
    header_blob, _, payload = rest.partition(b"\r\n\r\n")
    hdrs = {}
    for line in header_blob.decode().split("\r\n"):
        k, _, v = line.partition(":")
        hdrs[k.strip().lower()] = v.strip()
    return int(status_line.split()[1]), hdrs, payload


async def get_json(url: str) -> Any:
    status, _, body = await request(url)
    assert status == 200, (status, body)
    return json.loads(body)


@asynccontextmanager
async def sse(url: str) -> AsyncIterator[AsyncIterator[tuple[str, Any]]]:
    """The (event, data) pairs of a Server-Sent Events stream."""
    u = urlsplit(url)
    reader, writer = await asyncio.open_connection(u.hostname, u.port)
    writer.write(f"GET {u.path} HTTP/1.1\r\nHost: {u.netloc}\r\nAccept: text/event-stream\r\n\r\n".encode())
    await writer.drain()
    head = await reader.readuntil(b"\r\n\r\n")
    assert b"200 OK" in head and b"text/event-stream" in head, head

    async def events() -> AsyncIterator[tuple[str, Any]]:
        event, data = "message", ""
        while True:
            line = (await reader.readline()).decode().rstrip("\n")
            if line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                data = line[6:]
            elif line == "" and data:
                yield event, json.loads(data)
                event, data = "message", ""

    try:
        yield events()
    finally:
        writer.close()
