"""Fixtures for flying against a real PX4 (SITL with SIH) from ``../shared/px4-sih``.

Each test gets a fresh PX4 on a free instance number (its ports 14540+i, 14580+i, 18570+i unused), stopped
by PID. Every PX4 instance sends its ground-station stream to UDP 14550: ``GcsListener`` reads it as
QGroundControl would (the flight mode in its heartbeats, the STATUSTEXT shown to the operator), and
sends a ground station's heartbeat back. Skipped, with the reason, when the PX4 folder is absent.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from sim.px4sih import Px4Sih, find_px4_sih

PX4_ROOT = find_px4_sih()
GCS_PORT = 14550
PX4_MAIN_MODES = {3: "POSCTL", 4: "AUTO", 6: "OFFBOARD"}
PX4_AUTO_SUBMODES = {2: "TAKEOFF", 3: "HOLD", 4: "MISSION", 5: "RTL", 6: "LAND"}


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def px4_root() -> Path:
    """The PX4 SIH folder; the test is skipped, saying why, where there is none."""
    if PX4_ROOT is None:
        pytest.skip("no PX4 SITL here: ../shared/px4-sih is absent (set AEROBELIEF_PX4_SIH to its folder)")
    return PX4_ROOT


def free_instance() -> int:
    """A PX4 instance number none of whose UDP ports is taken."""
    for i in range(1, 10):
        if all(_udp_free(p) for p in (14540 + i, 14580 + i, 18570 + i, 19450 + i)):
            return i
    raise RuntimeError("no free PX4 instance number (1-9): stop the other PX4 processes")


def px4_mode(custom_mode: int) -> str:
    """PX4's flight-mode name from a HEARTBEAT's custom_mode (main << 16 | sub << 24)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 4:
        return PX4_AUTO_SUBMODES.get(sub, f"AUTO.{sub}")
    return PX4_MAIN_MODES.get(main, f"MODE.{main}")


@dataclass
class GcsListener:
    """What a ground station on UDP 14550 sees of the autopilot with ``sysid``: its flight modes, and
    the STATUSTEXT of the autopilot and of the components PX4 forwards (the companion's)."""

    sysid: int
    modes: list[tuple[float, str]] = field(default_factory=list)
    """(monotonic time, flight mode) at every change of the autopilot's mode."""
    texts: list[tuple[int, int, str]] = field(default_factory=list)
    """(system id, component id, text) of every STATUSTEXT from this vehicle's link."""
    _stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        # A plain socket, not pymavlink's udpin: what counts is the sender's port, which tells this
        # vehicle's link apart from other PX4 instances (and their companions) on the same 14550.
        parser = mavutil.mavlink.MAVLink(None, srcSystem=255)
        parser.robust_parsing = True
        px4_gcs = ("127.0.0.1", 18570 + self.sysid - 1)
        # PX4 forwards a broadcast message (a companion's STATUSTEXT) only to a link on which it has
        # seen a component, so the listener sends a heartbeat as QGroundControl does, at 1 Hz.
        heartbeat = parser.heartbeat_encode(
            mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
        ).pack(parser)
        sent = 0.0
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(("0.0.0.0", GCS_PORT))
            sock.settimeout(0.2)
            while not self._stop.is_set():
                if time.monotonic() - sent >= 1.0:
                    sock.sendto(heartbeat, px4_gcs)
                    sent = time.monotonic()
                try:
                    data, sender = sock.recvfrom(65535)
                except TimeoutError:
                    continue
                if sender[1] != px4_gcs[1]:
                    continue
                for msg in parser.parse_buffer(data) or ():
                    self._seen(msg)

    def _seen(self, msg: Any) -> None:
        if msg.get_type() == "STATUSTEXT":
            self.texts.append((msg.get_srcSystem(), msg.get_srcComponent(), msg.text))
        elif (
            msg.get_type() == "HEARTBEAT"
            and msg.get_srcSystem() == self.sysid
            and msg.get_srcComponent() == 1
        ):
            mode = px4_mode(msg.custom_mode)
            if not self.modes or self.modes[-1][1] != mode:
                self.modes.append((time.monotonic(), mode))

    def stop(self) -> None:
        self._stop.set()

    def mode_after(self, t: float, timeout_s: float, wanted: set[str]) -> tuple[float, str] | None:
        """The first mode change into ``wanted`` after ``t`` (waiting up to ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for when, mode in self.modes:
                if when >= t and mode in wanted:
                    return when, mode
            time.sleep(0.1)
        return None


@pytest.fixture
def px4(tmp_path: Path) -> Iterator[Callable[..., Px4Sih]]:
    """``px4(speed=3, params={...}, home=(lat, lon, alt))`` starts PX4 SITL on a free instance."""
    root = px4_root()
    started: list[Px4Sih] = []

    def start(speed: float = 3.0, **kwargs: object) -> Px4Sih:
        sim = Px4Sih(root, instance=free_instance(), speed=speed, **kwargs)  # type: ignore[arg-type]
        sim.start(ready_wait_s=0.5)
        started.append(sim)
        return sim

    yield start
    for sim in started:
        log_text = sim.log()
        sim.stop()
        (tmp_path / f"px4-{sim.instance}.log").write_text(log_text, encoding="utf-8")


@pytest.fixture
def gcs() -> Iterator[Callable[[int], GcsListener]]:
    """``gcs(sysid)``: a ground-station listener on UDP 14550 for the test's PX4."""
    listeners: list[tuple[GcsListener, threading.Thread]] = []

    def start(sysid: int) -> GcsListener:
        listener = GcsListener(sysid)
        thread = threading.Thread(target=listener.run, daemon=True)
        thread.start()
        listeners.append((listener, thread))
        return listener

    yield start
    for listener, thread in listeners:
        listener.stop()
        thread.join(timeout=2)
