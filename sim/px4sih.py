"""A real PX4 autopilot to fly against: PX4 SITL with its built-in SIH quadrotor, started by the
``px4-sih`` script of a PX4 build folder (the project's CI uses ``../shared/px4-sih``)::

    with Px4Sih(find_px4_sih(), instance=1, speed=2) as px4:
        ...  # MAVSDK on px4.url (udpin://0.0.0.0:14541)

Instance ``i`` (0-9) sends its offboard/API stream to UDP 14540+i and has MAV_SYS_ID i+1. The script
prints the PX4 process id last and returns while PX4 runs; ``stop()`` ends it by that id (SIGTERM:
a clean shutdown in 1-2 s). Every start gets a fresh working directory, so a fresh vehicle; one
made here (no ``workdir`` given) is removed by ``stop()``, so read ``log()`` before it.

A build folder copied without its symlinks (``bin/px4-<module>`` saved as 3-byte files reading
``px4``) cannot start: PX4's startup script runs those names as commands. Such a folder is run
through an overlay of symlinks in a temporary directory, so the folder itself stays read-only.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Self

PX4_SIH_ENV = "AEROBELIEF_PX4_SIH"
"""Environment variable naming the PX4 SIH build folder (the one holding the ``px4-sih`` script)."""


class Px4SihError(RuntimeError):
    """PX4 SITL could not be started or stopped; the message says why."""


def find_px4_sih(start: Path | None = None) -> Path | None:
    """The PX4 SIH folder: ``$AEROBELIEF_PX4_SIH``, else ``shared/px4-sih`` beside or above ``start``
    (default: this source tree). None when there is none."""
    env = os.environ.get(PX4_SIH_ENV)
    if env:
        return Path(env) if (Path(env) / "px4-sih").is_file() else None
    here = (start or Path(__file__)).resolve()
    for parent in here.parents:
        if (parent / "shared" / "px4-sih" / "px4-sih").is_file():
            return parent / "shared" / "px4-sih"
    return None


def _aliases_broken(root: Path) -> bool:
    probe = root / "bin" / "px4-param"
    return probe.exists() and not probe.is_symlink() and not os.access(probe, os.X_OK)


def runnable_root(root: Path) -> Path:
    """``root`` itself, or an overlay of symlinks that restores its ``bin/px4-*`` aliases."""
    if not _aliases_broken(root):
        return root
    overlay = Path(tempfile.gettempdir()) / f"aerobelief-px4-sih-{os.getuid()}"
    stamp = overlay / ".source"
    if stamp.is_file() and stamp.read_text(encoding="utf-8") == str(root.resolve()):
        return overlay
    shutil.rmtree(overlay, ignore_errors=True)
    (overlay / "bin").mkdir(parents=True)
    for name in ("px4-sih", "etc", "LICENSE"):
        if (root / name).exists():
            (overlay / name).symlink_to((root / name).resolve())
    for entry in (root / "bin").iterdir():
        alias = entry.is_file() and entry.stat().st_size <= 8 and entry.read_bytes().strip() == b"px4"
        (overlay / "bin" / entry.name).symlink_to("px4" if alias else entry.resolve())
    stamp.write_text(str(root.resolve()), encoding="utf-8")
    return overlay


class Px4Sih:
    """One PX4 SITL process (SIH quadrotor), started and stopped by process id."""

    def __init__(
        self,
        root: Path,
        instance: int = 0,
        speed: float = 1.0,
        home: tuple[float, float, float] | None = None,
        params: dict[str, float | int] | None = None,
        workdir: Path | None = None,
    ) -> None:
        if not 0 <= instance <= 9:
            raise Px4SihError(f"instance must be 0-9 (instances 10 and up share one port), got {instance}")
        self.root = root
        self.instance = instance
        self.speed = speed
        self.home = home
        self.params = dict(params or {})
        self.workdir = workdir
        self._made_workdir = False
        self.pid: int | None = None

    @property
    def url(self) -> str:
        """MAVSDK connection string of the offboard/API link."""
        return f"udpin://0.0.0.0:{14540 + self.instance}"

    @property
    def sysid(self) -> int:
        return self.instance + 1

    def start(self, ready_wait_s: float = 0.0) -> None:
        """Start PX4 (the script returns at once); optionally wait a little for its start-up."""
        script = runnable_root(self.root) / "px4-sih"
        args = [str(script), "--instance", str(self.instance), "--speed", f"{self.speed:g}"]
        if self.home is not None:
            args += ["--home", ",".join(f"{x:.7f}" for x in self.home)]
        for name, value in self.params.items():
            args += ["--param", f"{name}={value}"]
        if self.workdir is None:  # the script makes one too, but then only its output would name it
            self.workdir = Path(tempfile.mkdtemp(prefix=f"px4-sih-{self.instance}."))
            self._made_workdir = True
        args += ["--workdir", str(self.workdir)]
        try:
            self._launch(script, args, ready_wait_s)
        except Px4SihError:
            self.stop()  # a failed start leaves neither a process nor its folder behind
            raise

    def _launch(self, script: Path, args: list[str], ready_wait_s: float) -> None:
        """Run the start script and keep PX4's process id; Px4SihError if PX4 is not running after."""
        try:
            done = subprocess.run(args, capture_output=True, text=True, timeout=30, check=False)
        except (OSError, subprocess.TimeoutExpired) as err:
            raise Px4SihError(f"{script}: {err}") from None
        lines = done.stdout.strip().splitlines()
        if done.returncode != 0 or not lines or not lines[-1].strip().isdigit():
            raise Px4SihError(f"{script} failed (exit {done.returncode}): {done.stderr.strip()[-800:]}")
        self.pid = int(lines[-1])
        if ready_wait_s > 0:
            time.sleep(ready_wait_s)
        if not self.running:
            raise Px4SihError(f"PX4 exited right after its start; its log:\n{self.log()[-2000:]}")

    @property
    def running(self) -> bool:
        if self.pid is None:
            return False
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        return True

    def log(self) -> str:
        """PX4's console log (``px4.log`` in its working directory)."""
        path = self.workdir / "px4.log" if self.workdir is not None else None
        return path.read_text(encoding="utf-8", errors="replace") if path and path.is_file() else ""

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM, then SIGKILL if PX4 has not ended within ``timeout_s``; then remove the working
        directory if this object made it (PX4 writes about 15 MB there: logs, dataman, parameters)."""
        try:
            self._end_process(timeout_s)
        finally:
            if self._made_workdir and self.workdir is not None:
                shutil.rmtree(self.workdir, ignore_errors=True)
                self.workdir, self._made_workdir = None, False

    def _end_process(self, timeout_s: float) -> None:
        if self.pid is None:
            return
        pid, self.pid = self.pid, None
        for sig, wait_s in ((signal.SIGTERM, timeout_s), (signal.SIGKILL, 5.0)):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                return
            deadline = time.monotonic() + wait_s
            while time.monotonic() < deadline:
                try:
                    os.kill(pid, 0)
                    with contextlib.suppress(ChildProcessError):  # setsid: usually not our child
                        os.waitpid(pid, os.WNOHANG)
                except ProcessLookupError:
                    return
                time.sleep(0.1)

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
