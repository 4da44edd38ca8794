"""Ground-station commands: authenticated, fresh, never replayed, and admitted only where they are safe.

A command on ``cmd/<name>`` is a ``CommandPayload`` whose ``mac`` is the hex HMAC-SHA256, under the
shared key, of the *canonical form*: the received JSON object without ``mac``, serialised with sorted
keys, no whitespace and UTF-8 (``canonical_bytes``). The checks, in order, each with its reply:

1. at most ``max_payload_bytes``, a JSON object matching the model (no unknown fields: no command
   carries a position), ``command`` equal to the topic's name, our ``vehicle_id``  -> ``malformed``
2. the MAC                                                                    -> ``unauthenticated``
3. ``timestamp_us`` within +/- ``window_s`` of the vehicle clock               -> ``stale``
4. the nonce not seen before (remembered for 2x window_s)                       -> ``replayed``
5. the mission phase allows it (``ALLOWED_IN``)                                 -> ``not_allowed``

Every command gets a reply on ``cmd/<name>/reply``; an admitted one then runs its callback, and the
outcome follows as a ``command`` event. Commands only make the vehicle safer: pause holds, abort
holds and lands, rtl returns, land lands; none moves it to a position, so none can leave the fence.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
import logging
import secrets
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from companion.telemetry.config import CommandConfig
from companion.telemetry.contract import (
    CommandName,
    CommandPayload,
    CommandReply,
    CommandResult,
    MissionPhase,
    now_us,
)
from companion.telemetry.mission_state import MissionState
from companion.telemetry.publisher import TelemetryPublisher

log = logging.getLogger("companion.telemetry.commands")

_P = MissionPhase
ALLOWED_IN: dict[CommandName, frozenset[MissionPhase]] = {
    CommandName.PAUSE: frozenset({_P.SEARCHING}),
    CommandName.RESUME: frozenset({_P.PAUSED}),
    CommandName.ABORT: frozenset({_P.TAKEOFF, _P.SEARCHING, _P.PAUSED, _P.FINISHED, _P.RETURNING}),
    CommandName.RTL: frozenset({_P.TAKEOFF, _P.SEARCHING, _P.PAUSED, _P.FINISHED}),
    CommandName.LAND: frozenset({_P.TAKEOFF, _P.SEARCHING, _P.PAUSED, _P.FINISHED, _P.RETURNING}),
}
"""Where each command makes sense: pause only while searching, resume only while paused, the rest
while airborne and not already doing something at least as safe (landing is the end of every path)."""

PHASE_AFTER: dict[CommandName, MissionPhase] = {
    CommandName.PAUSE: _P.PAUSED,
    CommandName.RESUME: _P.SEARCHING,
    CommandName.ABORT: _P.LANDING,
    CommandName.RTL: _P.RETURNING,
    CommandName.LAND: _P.LANDING,
}


def canonical_bytes(fields: dict[str, Any]) -> bytes:
    """The signed form: the JSON object without ``mac``, sorted keys, compact separators, UTF-8."""
    body = {k: v for k, v in fields.items() if k != "mac"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()


def compute_mac(key: bytes, fields: dict[str, Any]) -> str:
    return hmac.new(key, canonical_bytes(fields), hashlib.sha256).hexdigest()


def sign_command(
    key: bytes,
    command: CommandName | str,
    vehicle_id: str,
    issuer: str = "gcs",
    timestamp_us: int | None = None,
    nonce: str | None = None,
) -> CommandPayload:
    """A signed command as a ground station sends it."""
    fields: dict[str, Any] = {
        "schema_version": 1,
        "command": CommandName(command).value,
        "vehicle_id": vehicle_id,
        "timestamp_us": now_us() if timestamp_us is None else timestamp_us,
        "nonce": nonce or secrets.token_hex(16),
        "issuer": issuer,
    }
    return CommandPayload.model_validate({**fields, "mac": compute_mac(key, fields)})


@dataclass(frozen=True, slots=True)
class Verdict:
    result: CommandResult
    detail: str
    command: CommandPayload | None = None
    nonce: str | None = None

    @property
    def accepted(self) -> bool:
        return self.result is CommandResult.ACCEPTED


class CommandVerifier:
    """Checks 1-4 of the module docstring (authentication, freshness, replay); no knowledge of the mission."""

    def __init__(
        self, key: bytes, vehicle_id: str, config: CommandConfig, clock_us: Callable[[], int] = now_us
    ) -> None:
        if len(key) < config.min_key_bytes:
            raise ValueError(f"command key of {len(key)} bytes; need at least {config.min_key_bytes}")
        self._key = key
        self.vehicle_id = vehicle_id
        self.config = config
        self.clock_us = clock_us
        self._nonces: OrderedDict[str, int] = OrderedDict()
        """nonce -> expiry (vehicle clock, us), oldest first."""

    def verify(self, topic_command: str, raw: bytes) -> Verdict:
        cfg = self.config
        if len(raw) > cfg.max_payload_bytes:
            return Verdict(CommandResult.MALFORMED, f"payload of {len(raw)} bytes > {cfg.max_payload_bytes}")
        try:
            fields = json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            return Verdict(CommandResult.MALFORMED, f"not JSON: {err}")
        if not isinstance(fields, dict):
            return Verdict(CommandResult.MALFORMED, "not a JSON object")
        nonce = fields.get("nonce") if isinstance(fields.get("nonce"), str) else None
        try:
            cmd = CommandPayload.model_validate(fields)
        except ValidationError as err:
            problems = "; ".join(
                f"{'.'.join(map(str, e['loc'])) or '<root>'}: {e['msg']}" for e in err.errors()
            )
            return Verdict(CommandResult.MALFORMED, problems, nonce=nonce)
        if cmd.command.value != topic_command:
            return Verdict(
                CommandResult.MALFORMED, f"command {cmd.command} sent on cmd/{topic_command}", nonce=nonce
            )
        if cmd.vehicle_id != self.vehicle_id:
            return Verdict(
                CommandResult.MALFORMED,
                f"for vehicle {cmd.vehicle_id!r}, this is {self.vehicle_id!r}",
                nonce=nonce,
            )
        if not hmac.compare_digest(compute_mac(self._key, fields), cmd.mac):
            return Verdict(CommandResult.UNAUTHENTICATED, "bad MAC", nonce=nonce)
        now = self.clock_us()
        window_us = round(cfg.window_s * 1e6)
        skew_s = (cmd.timestamp_us - now) / 1e6
        if abs(cmd.timestamp_us - now) > window_us:
            return Verdict(
                CommandResult.STALE,
                f"timestamp {skew_s:+.1f} s off (window +/-{cfg.window_s:g} s)",
                nonce=nonce,
            )
        self._expire(now)
        if cmd.nonce in self._nonces:
            return Verdict(CommandResult.REPLAYED, "nonce already used", nonce=nonce)
        if len(self._nonces) >= cfg.nonce_cache_size:
            return Verdict(CommandResult.BUSY, "too many commands in the replay window", nonce=nonce)
        # Kept past the window's far edge: a replay later than that is stale anyway.
        self._nonces[cmd.nonce] = now + 2 * window_us
        return Verdict(CommandResult.ACCEPTED, "authenticated", cmd, nonce)

    def _expire(self, now_us_: int) -> None:
        while self._nonces:
            nonce, expiry = next(iter(self._nonces.items()))
            if expiry > now_us_:
                break
            del self._nonces[nonce]


Callback = Callable[[], Awaitable[None]]


@dataclass(frozen=True, slots=True)
class CommandCallbacks:
    """What each admitted command does (the flight side provides them; none takes a position)."""

    pause: Callback
    """Hold position (and make the mission wait: ``MissionState.wait_while_paused``)."""
    resume: Callback
    abort: Callback
    """Hold, then land."""
    rtl: Callback
    land: Callback

    def of(self, name: CommandName) -> Callback:
        cb: Callback = getattr(self, name.value)
        return cb


class CommandHandler:
    """The command side task: verify, admit by phase, reply, run the callback, report the outcome."""

    def __init__(
        self,
        publisher: TelemetryPublisher,
        verifier: CommandVerifier,
        mission: MissionState,
        callbacks: CommandCallbacks,
    ) -> None:
        self.publisher = publisher
        self.verifier = verifier
        self.mission = mission
        self.callbacks = callbacks
        # Subscribing now makes the publisher's first connection listen for commands.
        self._inbox = publisher.command_inbox()

    def judge(self, leaf: str, raw: bytes) -> tuple[CommandReply, CommandPayload | None]:
        """The reply to one received message, and the command when it is admitted (phase updated)."""
        name = leaf.split("/")[1]
        verdict = self.verifier.verify(name, raw)
        phase = self.mission.phase
        cmd = verdict.command
        if cmd is not None and phase not in ALLOWED_IN[cmd.command]:
            allowed = ", ".join(sorted(p.value for p in ALLOWED_IN[cmd.command]))
            verdict = Verdict(
                CommandResult.NOT_ALLOWED,
                f"not allowed in state {phase}; only in: {allowed}",
                nonce=cmd.nonce,
            )
            cmd = None
        reply = CommandReply(
            timestamp_us=now_us(),
            command=CommandName(name),
            nonce=verdict.nonce,
            result=verdict.result,
            accepted=verdict.accepted,
            detail=verdict.detail,
            phase=phase,
        )
        if cmd is not None:
            self.mission.set_phase(PHASE_AFTER[cmd.command], f"command {cmd.command} from {cmd.issuer}")
        return reply, cmd

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            while True:
                leaf, raw = await self._inbox.get()
                parts = leaf.split("/")
                if len(parts) != 2 or parts[1] not in CommandName.__members__.values():
                    log.warning("ignored message on unknown command topic %s", leaf)
                    continue
                reply, cmd = self.judge(leaf, raw)
                self.publisher.publish_reply(f"{leaf}/reply", reply)
                if cmd is None:
                    log.warning("command %s refused: %s (%s)", parts[1], reply.result, reply.detail)
                    continue
                log.info("command %s from %s admitted", cmd.command, cmd.issuer)
                tg.create_task(self._execute(cmd, reply.phase))

    async def _execute(self, cmd: CommandPayload, before: MissionPhase) -> None:
        info = {"command": cmd.command.value, "nonce": cmd.nonce, "issuer": cmd.issuer}
        try:
            await self.callbacks.of(cmd.command)()
        except Exception as err:  # reported as an event; the operator can send a safer command next
            log.error("command %s failed: %r", cmd.command, err)
            if self.mission.phase == PHASE_AFTER[cmd.command]:
                self.mission.set_phase(before, f"command {cmd.command} failed")
            self.publisher.publish_event(
                "command", {**info, "result": "failed", "error": repr(err)}, step=self.mission.step
            )
            return
        self.publisher.publish_event("command", {**info, "result": "done"}, step=self.mission.step)
