"""A MAVLink 2 UDP link (pymavlink codec over a non-blocking socket) and the telemetry log writer."""

from __future__ import annotations

import socket
import struct
import time
from pathlib import Path
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

AUTOPILOT_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
_MAX_DATAGRAM = 65535


class TlogWriter:
    """QGroundControl's .tlog: each message prefixed by its wall-clock time (big-endian uint64, µs)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = path.open("wb")

    def write(self, buffer: bytes) -> None:
        self._file.write(struct.pack(">Q", int(time.time() * 1e6)) + buffer)

    def close(self) -> None:
        self._file.close()


class UdpLink:
    """One MAVLink peer over UDP: we bind ``local_port`` (0 = any) and send to ``remote``.

    Like PX4's ``mavlink start -u <local> -o <remote>``: the peer (MAVSDK ``udpin://``, QGroundControl)
    listens on the remote port and answers to our source address.
    """

    def __init__(
        self,
        name: str,
        remote: tuple[str, int],
        local_port: int,
        sysid: int,
        tlog: TlogWriter | None = None,
    ) -> None:
        self.name = name
        self.remote = remote
        self.tlog = tlog
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("0.0.0.0", local_port))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPONENT_ID)
        self.mav.robust_parsing = True
        self.sent = 0
        self.received = 0

    @property
    def local_port(self) -> int:
        return int(self.sock.getsockname()[1])

    def send(self, msg: mavlink.MAVLink_message) -> None:
        buffer = msg.pack(self.mav)
        try:
            self.sock.sendto(buffer, self.remote)
        except OSError:
            return  # nobody listening yet (ICMP port unreachable): UDP telemetry is fire-and-forget
        self.sent += 1
        if self.tlog is not None:
            self.tlog.write(buffer)

    def receive(self) -> list[mavlink.MAVLink_message]:
        """Every message waiting on the socket."""
        messages: list[mavlink.MAVLink_message] = []
        while True:
            try:
                data = self.sock.recv(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            parsed = self.mav.parse_buffer(data) or []
            for msg in parsed:
                if msg.get_type() == "BAD_DATA":
                    continue
                messages.append(msg)
                if self.tlog is not None:
                    self.tlog.write(bytes(msg.get_msgbuf()))
        self.received += len(messages)
        return messages

    def close(self) -> None:
        self.sock.close()
