"""A private mosquitto broker process (tests and local demos): generated config, loopback, own port.

    with MosquittoBroker(tmp_dir) as broker:       # starts on a free port
        link = LinkConfig.from_url(broker.url, vehicle_id="uav1")
        broker.stop(); broker.start()              # an outage, same port, sessions persisted

Never a system service: the process is ours, stopped by its pid.
"""

from __future__ import annotations

import os
import pwd
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path
from types import TracebackType
from typing import Self

DEFAULT_EXECUTABLES = ("mosquitto", "/usr/sbin/mosquitto")


def find_mosquitto() -> str | None:
    for name in DEFAULT_EXECUTABLES:
        path = shutil.which(name) or (name if Path(name).is_file() else None)
        if path:
            return path
    return None


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class MosquittoBroker:
    def __init__(
        self,
        workdir: Path,
        port: int | None = None,
        users: dict[str, str] | None = None,
        tls: tuple[Path, Path, Path] | None = None,
        executable: str | None = None,
        start_timeout_s: float = 5.0,
    ) -> None:
        """``users``: name -> password (then anonymous clients are refused); ``tls``: (CA, certificate,
        key) PEM paths of a TLS listener."""
        exe = executable or find_mosquitto()
        if exe is None:
            raise FileNotFoundError("mosquitto not found (Debian: apt-get install mosquitto)")
        self.executable = exe
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.port = port or free_tcp_port()
        self.start_timeout_s = start_timeout_s
        self.log_path = self.workdir / "mosquitto.log"
        self.config_path = self.workdir / "mosquitto.conf"
        self._proc: subprocess.Popen[bytes] | None = None
        lines = [
            # Started as root, mosquitto would switch to its own user and lose access to workdir.
            f"user {pwd.getpwuid(os.getuid()).pw_name}",
            f"listener {self.port} 127.0.0.1",
            # Persistence keeps sessions and queued QoS-1 messages across stop()/start().
            "persistence true",
            f"persistence_location {self.workdir}/",
            f"log_dest file {self.log_path}",
        ]
        self.tls = tls
        if tls is not None:
            ca, cert, key = tls
            lines += [f"cafile {ca}", f"certfile {cert}", f"keyfile {key}"]
        if users:
            pw = self.workdir / "passwd"
            pw.write_text("")
            passwd = shutil.which("mosquitto_passwd")
            if passwd is None:
                raise FileNotFoundError("mosquitto_passwd not found (Debian package mosquitto)")
            for user, password in users.items():
                subprocess.run([passwd, "-b", str(pw), user, password], check=True, capture_output=True)
            lines += ["allow_anonymous false", f"password_file {pw}"]
        else:
            lines.append("allow_anonymous true")
        self.config_path.write_text("\n".join(lines) + "\n")

    @property
    def url(self) -> str:
        if self.tls is not None:
            return f"mqtts://localhost:{self.port}?ca={self.tls[0]}"
        return f"mqtt://127.0.0.1:{self.port}"

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> None:
        if self.running:
            return
        self._proc = subprocess.Popen(
            [self.executable, "-c", str(self.config_path)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode() if self._proc.stderr else ""
                raise RuntimeError(f"mosquitto exited with {self._proc.returncode}: {err.strip()}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.2):
                    return
            except OSError:
                time.sleep(0.02)
        self.stop()
        raise TimeoutError(f"mosquitto did not listen on {self.port} within {self.start_timeout_s} s")

    def stop(self) -> None:
        """SIGTERM (mosquitto saves its persistence file), SIGKILL if it lingers."""
        proc, self._proc = self._proc, None
        if proc is None or proc.poll() is not None:
            return
        proc.send_signal(signal.SIGCONT)  # a frozen broker would not act on SIGTERM
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if proc.stderr:
            proc.stderr.close()

    def freeze(self) -> None:
        """Hang the broker (SIGSTOP): its connections stay open and nothing is answered, as with a
        broker host that stalls. ``thaw()`` lets it go on."""
        if self._proc is not None:
            self._proc.send_signal(signal.SIGSTOP)

    def thaw(self) -> None:
        if self._proc is not None:
            self._proc.send_signal(signal.SIGCONT)

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
