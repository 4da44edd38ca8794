"""The renderer interface shared by both backends and the assembly of CameraFrames."""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from concurrent.futures import Executor
from dataclasses import dataclass
from types import TracebackType

import numpy as np
import numpy.typing as npt

from companion.geometry import tf_camera_to_world
from companion.lru import Lru
from companion.types import CameraFrame, Pose, ViewSet
from sim.render.camera import RigSpec
from sim.render.config import RenderConfig
from sim.render.mesh import SceneMesh

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ViewImages:
    """What a backend produced for one view (arrays owned by the caller; read-only once the
    renderer keeps them for poses met again)."""

    rgb: npt.NDArray[np.uint8] | None
    depth_m: npt.NDArray[np.float32]
    instance_id: npt.NDArray[np.int32]


class GLContextUnavailable(RuntimeError):
    """No headless OpenGL 3.3 context could be created (moderngl or EGL/Mesa missing)."""


def empty_rgb() -> npt.NDArray[np.uint8]:
    """The RGB image of a rig without a colour pass: shape (0, 0, 3)."""
    return np.zeros((0, 0, 3), dtype=np.uint8)


class Renderer(ABC):
    """Renders the four gimbal-stabilised views of a static scene at a vehicle pose.

    Frames: RGB (``rgb_size``; an empty (0, 0, 3) array when the rig has no colour pass, and then
    ``rgb_intrinsics`` equal ``depth_intrinsics``), metric ray depth clipped at ``max_range_m`` (sky
    and anything farther read exactly ``max_range_m``), and instance ids (0 for those pixels).
    """

    backend_name: str

    def __init__(self, mesh: SceneMesh, rig: RigSpec, config: RenderConfig):
        self.mesh = mesh
        self.rig = rig
        self.config = config
        self._views: Lru[bytes, list[ViewImages]] = Lru(config.view_cache_sets)
        """The last ``config.view_cache_sets`` renders by their camera transforms."""

    @property
    def device(self) -> str:
        """What does the work, in words (e.g. the OpenGL implementation)."""
        return self.backend_name

    def render(self, pose: Pose, timestamp_us: int = 0) -> ViewSet:
        """All four views at ``pose``, stamped with ``timestamp_us``."""
        tfs = self._transforms(pose)
        images = self._kept_views(tfs)
        if images is None:
            executor = self._render_executor()
            rendered = (
                self._render_views(tfs)
                if executor is None
                else executor.submit(self._render_views, tfs).result()
            )
            images = self._keep_views(tfs, rendered)
        return self._frames(pose, tfs, images, timestamp_us)

    async def render_async(self, pose: Pose, timestamp_us: int = 0) -> ViewSet:
        """``render`` for an event loop: kept images at once, else ``_render_views`` on the backend's
        own thread (one hand-off) or on the loop's default executor."""
        tfs = self._transforms(pose)
        images = self._kept_views(tfs)
        if images is None:
            loop = asyncio.get_running_loop()
            rendered = await loop.run_in_executor(self._render_executor(), self._render_views, tfs)
            images = self._keep_views(tfs, rendered)
        return self._frames(pose, tfs, images, timestamp_us)

    def _render_executor(self) -> Executor | None:
        """The thread ``_render_views`` must run on, if the backend has one (None: any thread)."""
        return None

    def _transforms(self, pose: Pose) -> list[F64]:
        return [tf_camera_to_world(pose, mount) for mount in self.rig.mounts]

    def _frames(self, pose: Pose, tfs: list[F64], images: list[ViewImages], timestamp_us: int) -> ViewSet:
        frames = {
            mount.name: CameraFrame(
                name=mount.name,
                rgb=empty_rgb() if img.rgb is None else img.rgb,
                depth_m=img.depth_m,
                rgb_intrinsics=self.rig.depth if self.rig.rgb is None else self.rig.rgb,
                depth_intrinsics=self.rig.depth,
                tf_camera_to_world=tf,
                timestamp_us=timestamp_us,
                max_range_m=self.rig.max_range_m,
                instance_id=img.instance_id,
            )
            for mount, tf, img in zip(self.rig.mounts, tfs, images, strict=True)
        }
        return ViewSet(pose=pose, frames=frames, timestamp_us=timestamp_us)

    @staticmethod
    def _views_key(tfs: list[F64]) -> bytes:
        return b"".join(tf.tobytes() for tf in tfs)

    def _kept_views(self, tfs: list[F64]) -> list[ViewImages] | None:
        """The images rendered lately at these camera transforms, if kept."""
        return self._views.get(self._views_key(tfs)) if self._views.size else None

    def _keep_views(self, tfs: list[F64], images: list[ViewImages]) -> list[ViewImages]:
        """Keep new images (read-only from now on, since later frames share them)."""
        if not self._views.size:
            return images
        for img in images:
            for array in (img.rgb, img.depth_m, img.instance_id):
                if array is not None:
                    array.setflags(write=False)
        self._views.put(self._views_key(tfs), images)
        return images

    @abstractmethod
    def _render_views(self, tfs: list[F64]) -> list[ViewImages]:
        """One ViewImages per camera-to-world transform, in order (on ``_render_executor()``'s thread,
        where the backend has one)."""

    def close(self) -> None:
        """Release backend resources; the renderer cannot render afterwards. Idempotent."""
        self._views.clear()
        self._close_backend()

    @abstractmethod
    def _close_backend(self) -> None:
        """The backend's part of ``close`` (idempotent)."""

    def __enter__(self) -> Renderer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
