"""embreex backend: CPU ray casting of the same mesh (the fallback where no EGL context exists).

One primary ray per pixel through its centre gives exact metric ray depth; the hit triangle gives the
id (terrain ids and colours from the cell under the hit point). RGB uses the NumPy twin of the GLSL
shading, with a shadow ray towards the sun instead of a shadow map. Rays are float32 (embree's type).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import embreex.mesh_construction as embree_mesh
import embreex.rtcore_scene as embree_scene
import numpy as np
import numpy.typing as npt

from companion.geometry import unit_rays
from companion.types import CameraIntrinsics
from sim.render.base import F64, Renderer, ViewImages
from sim.render.camera import RigSpec
from sim.render.config import RenderConfig
from sim.render.mesh import TERRAIN_LOOKUP, SceneMesh
from sim.render.shading import NumpyShader, to_uint8

F32 = npt.NDArray[np.float32]
_MISS = -1


@lru_cache(maxsize=8)
def _optical_rays(k: CameraIntrinsics) -> tuple[F32, F32, F32]:
    """x, y, z components (each (H*W,), contiguous float32) of the pixel rays in the optical frame."""
    rays = unit_rays(k).reshape(-1, 3).astype(np.float32)
    return rays[:, 0].copy(), rays[:, 1].copy(), rays[:, 2].copy()


def _world_rays(k: CameraIntrinsics, rot: F64) -> F32:
    """Unit world rays (H*W, 3) float32; three scalar multiply-adds beat a (N,3)@(3,3) matmul."""
    x, y, z = _optical_rays(k)
    r = rot.astype(np.float32)
    dirs = np.empty((len(x), 3), np.float32)
    for i in range(3):
        dirs[:, i] = x * r[i, 0] + y * r[i, 1] + z * r[i, 2]
    return dirs


@dataclass(frozen=True, slots=True)
class _Hits:
    """Primary-ray hits of one view; ``hit_dirs``, ``triangle``, ``dist_m``, ``u``, ``v`` hold the
    rays that hit, in pixel order."""

    origin: F64
    dirs: F32
    hit: npt.NDArray[np.bool_]
    hit_dirs: F32
    triangle: npt.NDArray[np.int32]
    dist_m: F32
    u: F32
    v: F32

    @staticmethod
    def cast(scene: embree_scene.EmbreeScene, origin: F64, dirs: F32) -> _Hits:
        origins = np.empty_like(dirs)
        origins[:] = origin.astype(np.float32)
        out = scene.run(origins, dirs, output=1)
        hit = out["primID"] != _MISS
        return _Hits(
            origin, dirs, hit, dirs[hit], out["primID"][hit], out["tfar"][hit], out["u"][hit], out["v"][hit]
        )

    def points(self, subset: npt.NDArray[np.bool_] | slice = slice(None)) -> F64:
        """World points of the hits (optionally a boolean subset of them)."""
        return self.origin + self.dist_m[subset, None].astype(np.float64) * self.hit_dirs[subset]


class EmbreeRenderer(Renderer):
    backend_name = "embree"

    def __init__(self, mesh: SceneMesh, rig: RigSpec, config: RenderConfig):
        super().__init__(mesh, rig, config)
        self._scene: embree_scene.EmbreeScene | None = embree_scene.EmbreeScene()
        embree_mesh.TriangleMesh(self._scene, mesh.vertices_ned, mesh.triangles)
        self._tri_normals = mesh.normals_ned[mesh.triangles].astype(np.float64)
        self._tri_colors = mesh.colors_rgb[mesh.triangles[:, 0]].astype(np.float64) / 255.0
        self._tri_ids = mesh.triangle_ids
        self._shader = NumpyShader(config.shading)

    @property
    def device(self) -> str:
        return "embree CPU ray casting (one thread)"

    @property
    def _live_scene(self) -> embree_scene.EmbreeScene:
        if self._scene is None:
            raise RuntimeError("renderer is closed")
        return self._scene

    def _close_backend(self) -> None:
        self._scene = None

    def _render_views(self, tfs: list[F64]) -> list[ViewImages]:
        return [self._render_view(tf) for tf in tfs]

    def _cast(self, tf: F64, k: CameraIntrinsics) -> _Hits:
        return _Hits.cast(self._live_scene, tf[:3, 3], _world_rays(k, tf[:3, :3]))

    def _render_view(self, tf: F64) -> ViewImages:
        k, max_range = self.rig.depth, np.float32(self.rig.max_range_m)
        hits = self._cast(tf, k)
        hit_ids = self._tri_ids[hits.triangle]
        terrain = hit_ids == TERRAIN_LOOKUP
        if terrain.any():
            p = hits.points(terrain)
            hit_ids[terrain] = self.mesh.terrain.instance_ids[self.mesh.terrain.cells(p[:, 0], p[:, 1])]
        in_range = hits.dist_m < max_range
        depth = np.full(k.width * k.height, max_range, np.float32)
        depth[hits.hit] = np.where(in_range, hits.dist_m, max_range)
        ids = np.zeros(k.width * k.height, np.int32)
        ids[hits.hit] = np.where(in_range, hit_ids, 0)
        rgb = None
        if self.rig.rgb is not None:
            rgb_hits = hits if self.rig.shared_size else self._cast(tf, self.rig.rgb)
            rgb = self._shade(rgb_hits).reshape(self.rig.rgb.height, self.rig.rgb.width, 3)
        return ViewImages(rgb, depth.reshape(k.height, k.width), ids.reshape(k.height, k.width))

    def _shade(self, hits: _Hits) -> npt.NDArray[np.uint8]:
        shader = self._shader
        color = np.empty((len(hits.dirs), 3))
        surface = np.zeros(len(hits.dirs), bool)
        near = hits.dist_m < self.config.color_far_m
        surface[np.flatnonzero(hits.hit)[near]] = True
        color[~surface] = shader.sky(hits.dirs[~surface].astype(np.float64))
        if not surface.any():
            return to_uint8(color)
        tri = hits.triangle[near]
        points = hits.points(near)
        u, v = hits.u[near].astype(np.float64), hits.v[near].astype(np.float64)
        tri_n = self._tri_normals[tri]
        normals = tri_n[:, 0] * (1.0 - u - v)[:, None] + tri_n[:, 1] * u[:, None] + tri_n[:, 2] * v[:, None]
        normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
        facing_away = np.einsum("nd,nd->n", normals, hits.hit_dirs[near]) > 0.0
        normals[facing_away] *= -1.0

        base = np.empty((len(tri), 3))
        is_terrain = self._tri_ids[tri] == TERRAIN_LOOKUP
        tp = points[is_terrain]
        sharpness = self.config.shading.terrain_edge_sharpness
        texture = shader.ground_texture(tp[:, 0], tp[:, 1])
        base[is_terrain] = self.mesh.terrain.colors_at(tp[:, 0], tp[:, 1], sharpness) * texture[:, None]
        obj = ~is_terrain
        base[obj] = self._tri_colors[tri[obj]] * shader.object_texture(points[obj])[:, None]
        dist = hits.dist_m[near].astype(np.float64)
        color[surface] = shader.shade(base, normals, self._sun_visibility(points, normals), dist)
        return to_uint8(color)

    def _sun_visibility(self, points: F64, normals: F64) -> F64:
        """1 where a shadow ray towards the sun escapes, 0 where it is blocked."""
        sun = self._shader.sun
        visibility = np.ones(len(points))
        if self.config.shading.shadow_darkening == 0.0:
            return visibility
        facing = normals @ sun > 0.0
        if facing.any():
            origins = points[facing] + normals[facing] * self.config.shading.shadow_normal_offset_m
            dirs = np.empty(origins.shape, np.float32)
            dirs[:] = sun.astype(np.float32)
            blocked = self._live_scene.run(origins.astype(np.float32), dirs, query="OCCLUDED")
            visibility[facing] = np.where(blocked != _MISS, 0.0, 1.0)
        return visibility
