"""Helpers of the SITL tests: the autopilot process handle and a bare pymavlink ground station."""

from __future__ import annotations

import socket
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

REPO = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Sitl:
    """A running autopilot process and where to reach it."""

    process: subprocess.Popen[bytes]
    sysid: int
    api_port: int
    gcs_port: int
    speed: float
    log_path: Path

    @property
    def url(self) -> str:
        return f"udpin://0.0.0.0:{self.api_port}"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")


def wait_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()


class RawGcs:
    """A bare pymavlink ground station listening on a port (as QGroundControl does on 14550)."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.1)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self._pending: list[mavlink.MAVLink_message] = []

    def receive(self, timeout_s: float = 0.1) -> list[mavlink.MAVLink_message]:
        deadline = time.monotonic() + timeout_s
        out: list[mavlink.MAVLink_message] = []
        while time.monotonic() < deadline:
            try:
                data, self.peer = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            out += [m for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        return out

    def wait_for(
        self,
        kind: str,
        predicate: Callable[[mavlink.MAVLink_message], bool] = lambda m: True,
        timeout_s: float = 5.0,
    ) -> mavlink.MAVLink_message | None:
        """The next message of ``kind`` matching ``predicate``; messages read past it wait for later calls."""
        deadline = time.monotonic() + timeout_s
        while True:
            for k, msg in enumerate(self._pending):
                if msg.get_type() == kind and predicate(msg):
                    del self._pending[: k + 1]
                    return msg
            self._pending.clear()
            if time.monotonic() >= deadline:
                return None
            self._pending = self.receive(0.05)

    def send(self, msg: mavlink.MAVLink_message) -> None:
        assert self.peer is not None, "nothing heard from the autopilot yet"
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def close(self) -> None:
        self.sock.close()
