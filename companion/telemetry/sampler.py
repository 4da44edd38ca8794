"""The telemetry-sampling side task: one coroutine per stream (pose, battery) under one TaskGroup.

A failed read (timeout, vehicle error, out-of-range value) costs one sample, is counted and logged,
and never ends the mission: telemetry is not worth an abort.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from pydantic import ValidationError

from companion.telemetry.config import SamplerConfig
from companion.telemetry.contract import BatteryPayload, Payload, PosePayload, now_us
from companion.telemetry.publisher import TelemetryPublisher
from companion.types import wrap_deg
from companion.vehicle.base import Vehicle

log = logging.getLogger("companion.telemetry.sampler")

_SAMPLE_ERRORS = (TimeoutError, RuntimeError, ValidationError)
"""What a read may fail with: timeouts, ``VehicleError`` (a RuntimeError), values outside the contract."""


@dataclass(frozen=True, slots=True)
class BatteryReading:
    remaining_percent: float
    """0..100 (MAVSDK 4.x ``Battery.remaining_percent``)."""
    voltage_v: float | None = None


class TelemetrySampler:
    def __init__(
        self,
        vehicle: Vehicle,
        publisher: TelemetryPublisher,
        config: SamplerConfig | None = None,
        battery: Callable[[], Awaitable[BatteryReading | None]] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.publisher = publisher
        self.config = config or SamplerConfig()
        self.battery = battery
        self.errors_total = 0

    async def _pose(self) -> Payload:
        s = await self.vehicle.state()
        p = s.pose
        return PosePayload(
            timestamp_us=now_us(),
            north_m=p.north_m,
            east_m=p.east_m,
            down_m=p.down_m,
            yaw_deg=wrap_deg(p.yaw_deg),
            altitude_agl_m=s.altitude_agl_m,
            armed=s.armed,
            flight_mode=s.flight_mode,
            vehicle_timestamp_us=max(0, s.timestamp_us),
        )

    async def _battery(self) -> Payload | None:
        assert self.battery is not None
        reading = await self.battery()
        if reading is None:
            return None
        return BatteryPayload(
            timestamp_us=now_us(), remaining_percent=reading.remaining_percent, voltage_v=reading.voltage_v
        )

    async def _stream(self, leaf: str, read: Callable[[], Awaitable[Payload | None]], rate_hz: float) -> None:
        period = 1.0 / rate_hz
        next_s = time.monotonic()
        while True:
            try:
                async with asyncio.timeout(self.config.state_timeout_s):
                    payload = await read()
                if payload is not None:
                    self.publisher.publish(leaf, payload)
            except _SAMPLE_ERRORS as err:
                self.errors_total += 1
                if self.errors_total == 1 or self.errors_total % 100 == 0:
                    log.warning("%s sample failed (%d so far): %r", leaf, self.errors_total, err)
            next_s += period
            # After a stall, restart the schedule instead of bursting to catch up.
            next_s = max(next_s, time.monotonic())
            await asyncio.sleep(next_s - time.monotonic())

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._stream("telemetry/pose", self._pose, self.config.pose_hz))
            if self.battery is not None:
                tg.create_task(self._stream("telemetry/battery", self._battery, self.config.battery_hz))
