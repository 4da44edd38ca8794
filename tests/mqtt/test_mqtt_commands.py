"""Commands through a real broker: every refusal gets a reply that says why; an authenticated abort runs
the abort callback and reports its outcome."""

from __future__ import annotations

import json
from typing import Any

import aiomqtt
import pytest

from companion.telemetry.commands import compute_mac, sign_command
from companion.telemetry.config import LinkConfig
from companion.telemetry.contract import MissionPhase, Topics, now_us

from .helpers import KEY, Collector, collecting, run, vehicle_side

pytestmark = pytest.mark.mqtt


def _replies(ground: Collector) -> list[Any]:
    return [m.parsed() for m in ground.messages if m.leaf.endswith("/reply")]


def test_refusals_are_answered_and_an_authenticated_abort_runs(link: LinkConfig) -> None:
    vid = link.vehicle_id
    topics = Topics(link.topic_prefix, vid)
    pause = sign_command(KEY, "pause", vid).to_bytes()
    with_position = json.loads(sign_command(KEY, "land", vid).to_bytes())
    with_position.update(north_m=100.0, east_m=0.0)  # "land over there": no command takes a position
    with_position["mac"] = compute_mac(KEY, with_position)
    sent: list[tuple[str, bytes, str]] = [
        ("rtl", sign_command(b"not the shared key!", "rtl", vid).to_bytes(), "unauthenticated"),
        ("pause", pause, "accepted"),
        ("pause", pause, "replayed"),
        ("land", sign_command(KEY, "land", vid, timestamp_us=now_us() - 60_000_000).to_bytes(), "stale"),
        ("land", b"land now!", "malformed"),
        ("land", json.dumps(with_position).encode(), "malformed"),
        ("rtl", sign_command(KEY, "rtl", "someone-else").to_bytes(), "malformed"),
        ("pause", sign_command(KEY, "pause", vid).to_bytes(), "not_allowed"),  # already paused
        ("abort", sign_command(KEY, "abort", vid).to_bytes(), "accepted"),
    ]

    async def exchange() -> tuple[list[Any], list[str], list[Any]]:
        async with (
            collecting(link) as ground,
            vehicle_side(link, MissionPhase.SEARCHING) as calls,
            aiomqtt.Client(link.host, link.port) as client,
        ):
            for i, (name, raw, _) in enumerate(sent):
                await client.publish(topics.command(name), raw, qos=1)
                await ground.wait_for(lambda n=i + 1: len(_replies(ground)) == n)  # type: ignore[misc]
            await ground.wait_for(lambda: sum(m.parsed().kind == "command" for m in ground.of("events")) == 2)
            outcomes = [m.parsed() for m in ground.of("events") if m.parsed().kind == "command"]
            return _replies(ground), calls, outcomes

    replies, calls, outcomes = run(exchange())
    assert [(r.command.value, r.result.value) for r in replies] == [(n, want) for n, _, want in sent]
    assert all(r.accepted == (r.result.value == "accepted") for r in replies)
    details = [r.detail for r in replies]
    assert (
        "bad MAC" in details[0]
        and "nonce already used" in details[2]
        and "s off (window +/-10 s)" in details[3]
    )
    assert "not JSON" in details[4] and "north_m" in details[5] and "'someone-else'" in details[6]
    assert "not allowed in state paused" in details[7]
    assert replies[-1].phase is MissionPhase.PAUSED
    assert calls == ["pause", "abort"]
    assert [(o.data["command"], o.data["result"]) for o in outcomes] == [("pause", "done"), ("abort", "done")]
