"""Fixtures for flying against the SITL autopilot: each test gets its own process, ports and system id."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from companion.vehicle.mavsdk_vehicle import MavsdkVehicleConfig

from .helpers import REPO, Sitl, free_udp_port

_SYSIDS = itertools.count(11 + os.getpid() % 100)


@pytest.fixture
def start_sitl(tmp_path: Path) -> Iterator[Callable[..., Sitl]]:
    """``start_sitl(speed=3.0, params={...}, tlog=path)`` runs ``python -m sim.autopilot``; stopped by PID."""
    started: list[Sitl] = []

    def start(
        speed: float = 3.0, params: dict[str, float | int] | None = None, tlog: Path | None = None
    ) -> Sitl:
        sysid, api, gcs = next(_SYSIDS), free_udp_port(), free_udp_port()
        args = [sys.executable, "-m", "sim.autopilot", "--sysid", str(sysid), "--mavlink-port", str(api),
                "--gcs-port", str(gcs), "--speed", str(speed)]  # fmt: skip
        for name, value in (params or {}).items():
            args += ["--param", f"{name}={value}"]
        if tlog is not None:
            args += ["--tlog", str(tlog)]
        log_path = tmp_path / f"sitl-{sysid}.log"
        with log_path.open("wb") as out:
            proc = subprocess.Popen(args, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
        sitl = Sitl(proc, sysid, api, gcs, speed, log_path)
        started.append(sitl)
        return sitl

    yield start
    for sitl in started:
        if sitl.process.poll() is None:
            sitl.process.terminate()
            try:
                sitl.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                sitl.process.kill()
                sitl.process.wait()


@pytest.fixture
def vehicle_config() -> MavsdkVehicleConfig:
    """Timeouts sized for a loaded 2-core test machine."""
    return MavsdkVehicleConfig(connect_timeout_s=20.0, ready_timeout_s=30.0)
