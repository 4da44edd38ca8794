"""The ground-station server over plain HTTP: page, snapshot, live stream, signed commands."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator
from typing import Any

import pytest
from mqtt.helpers import KEY, publish_raw, run, sample_payloads, vehicle_side

from companion.gcs.config import GcsConfig
from companion.gcs.server import serve_gcs
from companion.telemetry.config import LinkConfig
from companion.telemetry.contract import MissionPhase

from .client import get_json, request, sse

pytestmark = pytest.mark.mqtt


@contextlib.asynccontextmanager
async def station(link: LinkConfig, key: bytes | None = KEY, **cfg: Any) -> AsyncIterator[str]:
    """serve_gcs on a free port; yields the page URL once it has the broker."""
    ready: asyncio.Future[str] = asyncio.get_running_loop().create_future()
    task = asyncio.ensure_future(
        serve_gcs(
            link.url(),
            "127.0.0.1",
            0,
            link.vehicle_id,
            command_key=key,
            config=GcsConfig(**cfg),
            ready=ready.set_result,
        )
    )
    try:
        url = await asyncio.wait_for(ready, 5)
        for _ in range(200):
            if (await get_json(url + "api/state"))["broker_connected"]:
                break
            await asyncio.sleep(0.02)
        yield url
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def test_page_snapshot_and_static_files(link: LinkConfig) -> None:
    async def scenario() -> None:
        async with station(link) as url:
            status, headers, body = await request(url)
            assert status == 200 and headers["content-type"].startswith("text/html")
            assert b"/static/gcs.js" in body
            status, headers, _ = await request(url + "static/gcs.js")
            assert status == 200 and headers["content-type"].startswith("text/javascript")
            for bad in ("static/../server.py", "static/nope.js", "etc/passwd"):
                assert (await request(url + bad))[0] == 404, bad
            assert (await request(url + "api/state", method="POST"))[0] == 405
            snap = await get_json(url + "api/state")
            assert snap["vehicle_id"] == link.vehicle_id and snap["commands_enabled"]
            assert snap["command_phases"]["pause"] == ["searching"]

    run(scenario())


def test_messages_become_state_trajectory_and_stream_updates(link: LinkConfig) -> None:
    samples = sample_payloads(link.vehicle_id)

    async def scenario() -> None:
        async with station(link) as url, sse(url + "api/stream") as stream:
            event, snap = await anext(stream)
            assert event == "snapshot" and snap["latest"] == {}
            for leaf in ("state/mission", "telemetry/pose", "state/belief", "events"):
                await publish_raw(link, leaf, samples[leaf].to_bytes())
            await publish_raw(link, "events", samples["events"].to_bytes())  # a resent event
            await publish_raw(link, "telemetry/battery", b'{"remaining_percent": 0.5}')  # invalid: dropped
            got: list[dict[str, Any]] = []
            while len(got) < 4:
                event, data = await anext(stream)
                assert event == "update"
                got.append(data)
            assert [g["leaf"] for g in got] == ["state/mission", "telemetry/pose", "state/belief", "events"]
            assert got[1]["point"] == [1.5, -2.25, -10.0]
            state = await get_json(url + "api/state")
            assert state["trajectory"] == [[1.5, -2.25, -10.0]]
            assert len(state["events"]) == 1  # the resend was recognised
            assert "telemetry/battery" not in state["latest"]
            assert state["latest"]["state/belief"]["hotspots"][0]["score"] == 0.7

    run(scenario())


def test_commands_are_signed_here_and_answered_by_the_vehicle(link: LinkConfig) -> None:
    async def scenario() -> None:
        async with station(link) as url, vehicle_side(link, MissionPhase.SEARCHING) as calls:
            headers = {"X-AeroBelief-GCS": "1"}
            status, _, body = await request(url + "api/command/pause", "POST", {})
            assert status == 403 and b"x-aerobelief-gcs" in body  # no cross-site posts
            status, _, body = await request(url + "api/command/resume", "POST", headers)
            reply = json.loads(body)
            assert status == 200 and reply["result"] == "not_allowed" and calls == []
            status, _, body = await request(url + "api/command/pause", "POST", headers)
            reply = json.loads(body)
            assert status == 200 and reply["accepted"] and reply["result"] == "accepted"
            await asyncio.sleep(0.05)
            assert calls == ["pause"]
            assert (await request(url + "api/command/goto", "POST", headers))[0] == 404

    run(scenario())


def test_without_a_key_or_a_vehicle_commands_fail_clearly(link: LinkConfig) -> None:
    async def scenario() -> None:
        async with station(link, key=None) as url:
            status, _, body = await request(url + "api/command/land", "POST", {"X-AeroBelief-GCS": "1"})
            assert status == 403 and b"no command key" in body
        async with station(link, command_timeout_s=0.3) as url:
            status, _, body = await request(url + "api/command/land", "POST", {"X-AeroBelief-GCS": "1"})
            assert status == 504 and b"no reply" in body

    run(scenario())
