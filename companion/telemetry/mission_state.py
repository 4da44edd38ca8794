"""The mission phase as the ground station sees it, shared by the recorder, the command handler and the
flight code (which sets takeoff, landing, landed); every change is published on ``state/mission``
(retained) and as a ``phase`` event."""

from __future__ import annotations

import asyncio

from companion.telemetry.contract import MissionPayload, MissionPhase, now_us
from companion.telemetry.publisher import TelemetryPublisher

AIRBORNE: frozenset[MissionPhase] = frozenset(
    {
        MissionPhase.TAKEOFF,
        MissionPhase.SEARCHING,
        MissionPhase.PAUSED,
        MissionPhase.FINISHED,
        MissionPhase.RETURNING,
        MissionPhase.LANDING,
    }
)


class MissionState:
    def __init__(self, publisher: TelemetryPublisher | None, max_steps: int | None = None) -> None:
        self.publisher = publisher
        self.max_steps = max_steps
        self.phase = MissionPhase.IDLE
        self.step = 0
        self.action: str | None = None
        self.reason = ""
        self.termination: str | None = None
        self._not_paused = asyncio.Event()
        self._not_paused.set()

    def payload(self) -> MissionPayload:
        return MissionPayload(
            timestamp_us=now_us(),
            phase=self.phase,
            step=self.step,
            max_steps=self.max_steps,
            action=self.action,
            reason=self.reason,
            termination=self.termination,
        )

    def _publish(self) -> None:
        if self.publisher is not None:
            self.publisher.publish("state/mission", self.payload())

    def set_phase(self, phase: MissionPhase, reason: str = "") -> None:
        """Enter ``phase`` (no-op when already there); published as state and as a ``phase`` event."""
        if phase == self.phase:
            return
        previous, self.phase, self.reason = self.phase, phase, reason
        if phase == MissionPhase.PAUSED:
            self._not_paused.clear()
        else:
            self._not_paused.set()
        if self.publisher is not None:
            self.publisher.publish_event(
                "phase", {"from": previous.value, "to": phase.value, "reason": reason}, step=self.step
            )
        self._publish()

    def on_step(self, step: int, action: str, reason: str) -> None:
        """A decision was executed: ``step`` actions done, the last one ``action``."""
        self.step, self.action, self.reason = step, action, reason
        self._publish()

    def finish(self, termination: str) -> None:
        """The mission loop ended; still airborne until the flight code says landing/landed."""
        self.termination = termination
        if self.phase in AIRBORNE - {MissionPhase.LANDING, MissionPhase.RETURNING}:
            self.set_phase(MissionPhase.FINISHED, f"mission ended: {termination}")
        else:
            self._publish()

    @property
    def airborne(self) -> bool:
        return self.phase in AIRBORNE

    async def wait_while_paused(self) -> None:
        """Returns at once unless paused; then when resumed (or any other phase is entered)."""
        await self._not_paused.wait()
