"""Command authentication and admission, without a broker: every rejection path and its reason."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.telemetry.commands import (
    ALLOWED_IN,
    PHASE_AFTER,
    CommandCallbacks,
    CommandHandler,
    CommandVerifier,
    canonical_bytes,
    compute_mac,
    sign_command,
)
from companion.telemetry.config import CommandConfig, LinkConfig
from companion.telemetry.contract import CommandName, CommandResult, MissionPhase, now_us
from companion.telemetry.mission_state import MissionState
from companion.telemetry.publisher import TelemetryPublisher

from .helpers import KEY, run

VID = "uav1"
NOW_US = 1_700_000_000_000_000


class Clock:
    def __init__(self) -> None:
        self.t_us = NOW_US

    def __call__(self) -> int:
        return self.t_us


def verifier(clock: Clock | None = None, **cfg: Any) -> CommandVerifier:
    return CommandVerifier(KEY, VID, CommandConfig(**cfg), clock or Clock())


def signed(command: str = "abort", key: bytes = KEY, **kw: Any) -> bytes:
    kw.setdefault("timestamp_us", NOW_US)
    return sign_command(key, command, VID, **kw).to_bytes()


def test_a_signed_fresh_command_is_accepted() -> None:
    v = verifier()
    verdict = v.verify("abort", signed())
    assert verdict.accepted and verdict.command is not None and verdict.command.command is CommandName.ABORT


def test_wrong_key_and_tampering_are_unauthenticated() -> None:
    v = verifier()
    assert v.verify("abort", signed(key=b"k" * 32)).result is CommandResult.UNAUTHENTICATED
    fields = json.loads(signed())
    fields["issuer"] = "mallory"
    assert v.verify("abort", json.dumps(fields).encode()).result is CommandResult.UNAUTHENTICATED


def test_a_replay_is_refused_even_within_the_window() -> None:
    v = verifier()
    raw = signed()
    assert v.verify("abort", raw).accepted
    verdict = v.verify("abort", raw)
    assert verdict.result is CommandResult.REPLAYED and verdict.detail == "nonce already used"


@pytest.mark.parametrize("offset_s", [-10.5, 10.5, -3600.0])
def test_outside_the_window_is_stale(offset_s: float) -> None:
    v = verifier()
    verdict = v.verify("abort", signed(timestamp_us=NOW_US + round(offset_s * 1e6)))
    assert verdict.result is CommandResult.STALE
    assert f"{offset_s:+.1f} s off" in verdict.detail


def test_a_replay_after_the_nonce_expired_is_stale_not_accepted() -> None:
    clock = Clock()
    v = verifier(clock)
    raw = signed()
    assert v.verify("abort", raw).accepted
    clock.t_us += round(25e6)  # past 2 x window: the nonce is forgotten, the timestamp is old
    assert v.verify("abort", raw).result is CommandResult.STALE


def _mutated(**changes: Any) -> bytes:
    fields = json.loads(signed())
    fields.update(changes)
    fields["mac"] = compute_mac(KEY, fields)  # signed by the key holder: still refused by the schema
    return json.dumps(fields).encode()


@pytest.mark.parametrize(
    ("raw", "topic", "why"),
    [
        (b"\xff\xfe", "abort", "not JSON"),
        (b"[1, 2]", "abort", "not a JSON object"),
        (b'{"command": "abort"}', "abort", "Field required"),
        (_mutated(north_m=10.0, east_m=5.0), "abort", "north_m: Extra inputs"),
        (_mutated(command="goto"), "abort", "command: Input should be"),
        (signed("land"), "abort", "command land sent on cmd/abort"),
        (_mutated(vehicle_id="uav2"), "abort", "for vehicle 'uav2'"),
        (_mutated(nonce="short"), "abort", "nonce: String should match"),
        (b"{" + b" " * 5000 + b"}", "abort", "payload of 5002 bytes"),
    ],
)
def test_malformed_commands_say_why(raw: bytes, topic: str, why: str) -> None:
    verdict = verifier().verify(topic, raw)
    assert verdict.result is CommandResult.MALFORMED
    assert why in verdict.detail


def test_a_full_nonce_cache_refuses_instead_of_forgetting() -> None:
    v = verifier(nonce_cache_size=16)
    for _ in range(16):
        assert v.verify("pause", signed("pause")).accepted
    assert v.verify("pause", signed("pause")).result is CommandResult.BUSY


def test_short_keys_are_refused() -> None:
    with pytest.raises(ValueError, match="at least 16"):
        CommandVerifier(b"short", VID, CommandConfig())


@settings(max_examples=50, deadline=None)
@given(st.permutations(["schema_version", "command", "vehicle_id", "timestamp_us", "nonce", "issuer", "mac"]))
def test_the_mac_does_not_depend_on_key_order(order: list[str]) -> None:
    fields = json.loads(signed())
    shuffled = {k: fields[k] for k in order}
    assert canonical_bytes(shuffled) == canonical_bytes(fields)
    assert verifier().verify("abort", json.dumps(shuffled).encode()).accepted


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(["command", "vehicle_id", "timestamp_us", "nonce", "issuer"]), data=st.data())
def test_any_change_to_a_signed_field_is_never_accepted(field: str, data: st.DataObject) -> None:
    fields = json.loads(signed())
    original = fields[field]
    if isinstance(original, int):
        new: Any = data.draw(
            st.integers(NOW_US - 5_000_000, NOW_US + 5_000_000).filter(lambda x: x != original)
        )
    else:
        new = data.draw(st.text(min_size=1, max_size=20).filter(lambda x: x != original))
    fields[field] = new
    assert not verifier().verify("abort", json.dumps(fields).encode()).accepted


async def _noop() -> None:
    return None


def _handler(phase: MissionPhase) -> CommandHandler:
    pub = TelemetryPublisher(LinkConfig(vehicle_id=VID))
    state = MissionState(pub)
    state.phase = phase
    callbacks = CommandCallbacks(_noop, _noop, _noop, _noop, _noop)
    return CommandHandler(pub, CommandVerifier(KEY, VID, CommandConfig()), state, callbacks)


@pytest.mark.parametrize("phase", list(MissionPhase))
@pytest.mark.parametrize("name", list(CommandName))
def test_admission_follows_the_phase_table(phase: MissionPhase, name: CommandName) -> None:
    async def judge() -> tuple[Any, MissionPhase]:
        h = _handler(phase)
        reply, _ = h.judge(f"cmd/{name}", sign_command(KEY, name, VID).to_bytes())
        return reply, h.mission.phase

    reply, after = run(judge())
    allowed = phase in ALLOWED_IN[name]
    assert reply.accepted is allowed
    assert reply.phase is phase
    if allowed:
        assert after is PHASE_AFTER[name]
    else:
        assert reply.result is CommandResult.NOT_ALLOWED and f"not allowed in state {phase}" in reply.detail
        assert after is phase


def test_pause_only_while_searching_resume_only_while_paused() -> None:
    assert ALLOWED_IN[CommandName.PAUSE] == {MissionPhase.SEARCHING}
    assert ALLOWED_IN[CommandName.RESUME] == {MissionPhase.PAUSED}
    for name in (CommandName.ABORT, CommandName.LAND, CommandName.RTL):
        assert not ALLOWED_IN[name] & {MissionPhase.IDLE, MissionPhase.LANDED, MissionPhase.LANDING}


def test_a_failing_callback_is_reported_and_the_phase_restored() -> None:
    async def scenario() -> tuple[MissionPhase, list[dict[str, Any]]]:
        async def broken() -> None:
            raise RuntimeError("autopilot refused")

        pub = TelemetryPublisher(LinkConfig(vehicle_id=VID))
        state = MissionState(pub)
        state.set_phase(MissionPhase.SEARCHING)
        h = CommandHandler(
            pub,
            CommandVerifier(KEY, VID, CommandConfig()),
            state,
            CommandCallbacks(broken, _noop, _noop, _noop, _noop),
        )
        reply, cmd = h.judge("cmd/pause", sign_command(KEY, "pause", VID, timestamp_us=now_us()).to_bytes())
        assert reply.accepted and cmd is not None and state.phase is MissionPhase.PAUSED
        await h._execute(cmd, reply.phase)
        return state.phase, [e.data for e in pub._events if e.kind == "command"]

    phase, events = run(scenario())
    assert phase is MissionPhase.SEARCHING
    assert events[-1]["result"] == "failed" and "autopilot refused" in events[-1]["error"]
