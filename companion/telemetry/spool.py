"""The event spool: an append-only JSONL file, fsync'd per event, holding events the broker has not acked.

Events survive a broker outage and a companion crash: a new publisher loads what the last one left and
sends it first. The publisher trims the file once the broker has acknowledged everything in it.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from pydantic import ValidationError

from companion.telemetry.contract import EventPayload

log = logging.getLogger("companion.telemetry.spool")


class EventSpool:
    def __init__(self, path: Path, fsync: bool = True) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("ab")

    def load(self) -> list[EventPayload]:
        """Events a previous run left unsent; a torn last line (crash mid-write) is skipped."""
        events: list[EventPayload] = []
        with self.path.open("rb") as f:
            for n, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    events.append(EventPayload.model_validate_json(line))
                except ValidationError:
                    log.warning("%s:%d: unreadable spooled event skipped", self.path, n)
        return events

    def append(self, event: EventPayload) -> None:
        self._file.write(event.model_dump_json().encode() + b"\n")
        self._file.flush()
        if self.fsync:
            os.fsync(self._file.fileno())

    def rewrite(self, pending: list[EventPayload]) -> None:
        """Keep only ``pending`` (atomically: temp file, fsync, rename)."""
        if not pending:
            self._file.truncate(0)
            if self.fsync:
                os.fsync(self._file.fileno())
            return
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        with tmp.open("wb") as f:
            f.writelines(e.model_dump_json().encode() + b"\n" for e in pending)
            f.flush()
            os.fsync(f.fileno())
        self._file.close()
        os.replace(tmp, self.path)
        self._file = self.path.open("ab")

    def close(self) -> None:
        self._file.close()
