"""Interfaces of the perception side: the camera rig and the vision-language backend."""

from __future__ import annotations

from typing import Protocol

from companion.types import CameraFrame, Pose, TargetCue, TargetSpec, ViewObservation, ViewSet


class CameraRig(Protocol):
    async def capture(self, pose: Pose) -> ViewSet:
        """Four views at trigger time; ``pose`` is the vehicle pose used to stamp the extrinsics
        (simulated rigs also render at it)."""
        ...


class PerceptionBackend(Protocol):
    """Same signature whichever model answers: simulated observer, HTTP server or in-process model."""

    async def target_cue(self, target: TargetSpec, views: ViewSet) -> TargetCue: ...

    async def observe(
        self, frame: CameraFrame, target: TargetSpec, cue: TargetCue | None
    ) -> ViewObservation: ...
