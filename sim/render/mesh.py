"""Triangulation of a scene (primitives and terrain height field) into one mesh, once per scene.

The mesh is indexed (shared vertices: llvmpipe shades each vertex once per draw) in world NED
coordinates and is shared by both backends, so that they see exactly the same surfaces. Triangles
are grouped into *cull units* (terrain tiles, then objects sorted tile by tile), each a contiguous
triangle range with a bounding sphere.
Terrain vertices carry the instance id ``TERRAIN_LOOKUP``: their id and colour come from the terrain
cell under the surface point (``TerrainLookup``), which keeps road edges crisp.

Every surface is closed or seen from one side only (objects, the terrain from above), so every triangle is
wound to face its outward normal (``_front_facing``) and a rasteriser may cull back faces. Terrain
skirts, seen from either side of a crack, are two-sided: each is in the mesh once per winding.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from companion.geometry import GridMap
from sim.render.config import RenderConfig
from sim.world.scene import (
    PARTS_PER_OBJECT,
    TERRAIN_OBJECT_ID,
    PrimitiveKind,
    SceneObject,
    Terrain,
    encode_instance,
)

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]
I32 = npt.NDArray[np.int32]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]

TERRAIN_LOOKUP = -1
"""Vertex instance id meaning "take id and colour from the terrain cell under the point"."""


class SceneLike(Protocol):
    """What the renderer reads from a scene (sim.world.scene.Scene satisfies it)."""

    @property
    def terrain(self) -> Terrain: ...

    @property
    def objects(self) -> Sequence[SceneObject]: ...


@dataclass(frozen=True, slots=True)
class TerrainLookup:
    """Per-cell instance ids and colours of the terrain, indexed through its GridMap."""

    grid: GridMap
    instance_ids: I32
    """(rows, cols) ``encode_instance(TERRAIN_OBJECT_ID, surface)``."""
    colors_rgb: U8
    """(rows, cols, 3)."""

    def cells(self, north_m: npt.ArrayLike, east_m: npt.ArrayLike) -> tuple[I64, I64]:
        """Cell indices under world points, clamped to the grid (the mesh skirt is the edge cell)."""
        i, j = self.grid.world_to_cell(north_m, east_m)
        return np.clip(i, 0, self.grid.rows - 1), np.clip(j, 0, self.grid.cols - 1)

    def colors_at(self, north_m: F64, east_m: F64, edge_sharpness: float) -> F64:
        """Terrain colour (N, 3) in [0, 1], blended bilinearly between cell centres (clamped at the
        grid's edge) with the blend squeezed to 1/edge_sharpness of a cell around cell borders."""
        colors = self.colors_rgb.astype(np.float64) / 255.0
        g, half = self.grid, 0.5 * self.grid.resolution_m
        i0, j0 = g.world_to_cell(north_m - half, east_m - half)
        cn, ce = g.cell_to_world(i0, j0)

        def squeeze(f: F64) -> F64:
            return np.clip((f - 0.5) * edge_sharpness + 0.5, 0.0, 1.0)[:, None]

        fi = squeeze((north_m - cn) / g.resolution_m)
        fj = squeeze((east_m - ce) / g.resolution_m)
        ia, ib = np.clip(i0, 0, g.rows - 1), np.clip(i0 + 1, 0, g.rows - 1)
        ja, jb = np.clip(j0, 0, g.cols - 1), np.clip(j0 + 1, 0, g.cols - 1)
        south = colors[ia, ja] * (1 - fj) + colors[ia, jb] * fj
        north = colors[ib, ja] * (1 - fj) + colors[ib, jb] * fj
        return south * (1 - fi) + north * fi


@dataclass(frozen=True, slots=True)
class SceneMesh:
    vertices_ned: F32
    """(V, 3) vertex positions."""
    normals_ned: F32
    """(V, 3) unit outward normals (smooth on cylinders, cones and terrain)."""
    colors_rgb: U8
    """(V, 3); unused for terrain vertices."""
    instance_ids: I32
    """(V,) pixel id of the part, or TERRAIN_LOOKUP (equal on the three vertices of a triangle)."""
    triangles: I32
    """(T, 3) vertex indices."""
    unit_first: I64
    """(U,) first triangle of each cull unit; units are contiguous and in triangle order."""
    unit_count: I64
    """(U,) triangles per unit."""
    unit_center_ned: F64
    """(U, 3) bounding-sphere centres."""
    unit_radius_m: F64
    terrain: TerrainLookup
    terrain_units: int
    """Units ``[0, terrain_units)`` are terrain tiles, the others objects."""

    @property
    def triangle_count(self) -> int:
        return len(self.triangles)

    @property
    def triangle_ids(self) -> I32:
        """(T,) instance id of each triangle (TERRAIN_LOOKUP for terrain)."""
        return self.instance_ids[self.triangles[:, 0]]

    @property
    def triangle_vertices_ned(self) -> F32:
        """(T, 3, 3) corner positions of every triangle."""
        return self.vertices_ned[self.triangles]

    @property
    def bounds_ned(self) -> tuple[F64, F64]:
        """Axis-aligned bounds (min, max) of all geometry."""
        p = self.vertices_ned
        return p.min(axis=0).astype(np.float64), p.max(axis=0).astype(np.float64)


@dataclass(frozen=True, slots=True)
class _Block:
    """Part of the mesh under construction; ``unit`` gives each triangle's cull unit."""

    vertices: F64
    normals: F64
    colors: U8
    ids: I32
    triangles: I64
    unit: I64
    two_sided: bool = False
    """Triangles come in both windings (seen from either side); others face their normals."""


def _front_facing(vertices: F64, normals: F64, triangles: I64) -> I64:
    """``triangles`` with the corners of each reordered, where needed, so that its face normal
    ``(b - a) x (c - a)`` in NED points away from its vertex normals. The projection flips image rows,
    so that is counter-clockwise on screen seen from the normals' side: OpenGL's front face."""
    corners = vertices[triangles]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    flip = np.einsum("ij,ij->i", face, normals[triangles].sum(axis=1)) > 0.0
    out = triangles.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    return out


def _indexed(positions: F64, normals: F64) -> tuple[F64, F64, I64]:
    """Non-indexed triangles (T, 3, 3) -> shared vertices, normals and (T, 3) indices."""
    rows = np.concatenate([positions.reshape(-1, 3), normals.reshape(-1, 3)], axis=1)
    unique, inverse = np.unique(rows, axis=0, return_inverse=True)
    return unique[:, :3], unique[:, 3:], inverse.reshape(-1, 3).astype(np.int64)


@dataclass(frozen=True, slots=True)
class _Template:
    """Unit primitive in local (x, y, up): footprint centred on the origin, bottom at up = 0.

    Built as triangle soup (T, 3, 3); ``indexed`` shares equal (position, normal) vertices.
    """

    positions: F64  # (T, 3, 3)
    normals: F64  # (T, 3, 3)

    def indexed(self) -> tuple[F64, F64, I64]:
        return _indexed(self.positions, self.normals)


def _quads_to_triangles(quads: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """(Q, 4) vertex indices of quads -> (2Q, 3) triangles."""
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def _box_template() -> _Template:
    bits = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=np.float64)
    corners = bits - np.array([0.5, 0.5, 0.0])
    faces = np.array([[0, 2, 6, 4], [1, 5, 7, 3], [0, 4, 5, 1], [2, 3, 7, 6], [0, 1, 3, 2], [4, 6, 7, 5]])
    face_normals = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], float)
    tris = _quads_to_triangles(faces)
    normals = np.repeat(np.concatenate([face_normals, face_normals])[:, None, :], 3, axis=1)
    return _Template(corners[tris], normals)


def _ring(segments: int) -> tuple[F64, float]:
    """Rim angles (S+1, closing) and the vertex radius of the regular polygon whose radial distance,
    averaged over all directions, is 0.5: r_v cos(h) ln(sec h + tan h) / h = 0.5 with h = pi / S."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    h = math.pi / segments
    return angles, 0.5 * h / (math.cos(h) * math.log(1.0 / math.cos(h) + math.tan(h)))


def _cap(angles: F64, radius: float, up: float) -> _Template:
    s = len(angles) - 1
    rim = np.stack([radius * np.cos(angles), radius * np.sin(angles), np.full_like(angles, up)], axis=-1)
    centre = np.broadcast_to(np.array([0.0, 0.0, up]), (s, 3))
    pos = np.stack([centre, rim[:-1], rim[1:]], axis=1)
    nrm = np.broadcast_to(np.array([0.0, 0.0, 1.0 if up > 0 else -1.0]), pos.shape)
    return _Template(pos, np.array(nrm))


def _cylinder_template(segments: int) -> _Template:
    angles, r = _ring(segments)
    c, s = np.cos(angles), np.sin(angles)
    bottom = np.stack([r * c, r * s, np.zeros_like(c)], axis=-1)
    top = bottom + np.array([0.0, 0.0, 1.0])
    radial = np.stack([c, s, np.zeros_like(c)], axis=-1)
    k = np.arange(segments)
    quad_pos = np.stack([bottom[k], bottom[k + 1], top[k + 1], top[k]], axis=1)
    quad_nrm = np.stack([radial[k], radial[k + 1], radial[k + 1], radial[k]], axis=1)
    side_pos = np.concatenate([quad_pos[:, [0, 1, 2]], quad_pos[:, [0, 2, 3]]])
    side_nrm = np.concatenate([quad_nrm[:, [0, 1, 2]], quad_nrm[:, [0, 2, 3]]])
    caps = [_cap(angles, r, 0.0), _cap(angles, r, 1.0)]
    return _Template(
        np.concatenate([side_pos, *(t.positions for t in caps)]),
        np.concatenate([side_nrm, *(t.normals for t in caps)]),
    )


def _cone_template(segments: int) -> _Template:
    angles, r = _ring(segments)
    mid = 0.5 * (angles[:-1] + angles[1:])
    rim = np.stack([r * np.cos(angles), r * np.sin(angles), np.zeros_like(angles)], axis=-1)
    apex = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (segments, 3))
    side_pos = np.stack([rim[:-1], rim[1:], apex], axis=1)

    def slope_normal(a: F64) -> F64:
        # Outward normal of the unit cone's side (height 1, rim radius r) at angle a.
        n = np.stack([np.cos(a), np.sin(a), np.full_like(a, r)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    side_nrm = np.stack([slope_normal(angles[:-1]), slope_normal(angles[1:]), slope_normal(mid)], axis=1)
    cap = _cap(angles, r, 0.0)
    return _Template(np.concatenate([side_pos, cap.positions]), np.concatenate([side_nrm, cap.normals]))


def _place(vertices: F64, normals: F64, params: F64) -> tuple[F64, F64]:
    """Instantiate template vertices (V, 3) per primitive; params rows are
    (north, east, base_up, sx, sy, h, yaw_deg). Returns NED positions and normals, each (N, V, 3)."""
    scale = params[:, None, 3:6]
    yaw = np.radians(params[:, 6])[:, None]
    c, s = np.cos(yaw), np.sin(yaw)

    def to_ned(local: F64) -> F64:
        x, y, up = local[..., 0], local[..., 1], local[..., 2]
        return np.stack([c * x - s * y, s * x + c * y, -up], axis=-1)

    offset = np.stack([params[:, 0], params[:, 1], -params[:, 2]], axis=-1)[:, None, :]
    pos = to_ned(vertices[None] * scale) + offset
    nrm = normals[None] / scale  # normals transform with the inverse scale
    return pos, to_ned(nrm / np.linalg.norm(nrm, axis=-1, keepdims=True))


def _horizontal_centre(obj: SceneObject) -> tuple[float, float]:
    if not obj.primitives:
        return 0.0, 0.0
    return (
        sum(p.north_m for p in obj.primitives) / len(obj.primitives),
        sum(p.east_m for p in obj.primitives) / len(obj.primitives),
    )


def _object_block(objects: Sequence[SceneObject], config: RenderConfig) -> _Block | None:
    """All objects' triangles, ordered by cull unit (object rank in spatial tile order)."""
    kinds = {PrimitiveKind(p.kind) for o in objects for p in o.primitives}  # unknown kinds raise here
    if not kinds:
        return None
    templates = {
        PrimitiveKind.BOX: _box_template,
        PrimitiveKind.CYLINDER: lambda: _cylinder_template(config.cylinder_segments),
        PrimitiveKind.CONE: lambda: _cone_template(config.cylinder_segments),
    }
    centres = np.array([_horizontal_centre(o) for o in objects])
    tile = np.floor(centres / config.object_sort_tile_m).astype(np.int64)
    rank_of_object = np.empty(len(objects), np.int64)
    rank_of_object[np.lexsort((tile[:, 1], tile[:, 0]))] = np.arange(len(objects))

    parts: list[tuple[F64, F64, U8, I32, I64, I64, I64]] = []
    offset = 0
    for kind in sorted(kinds):
        rows = [
            (
                rank_of_object[k],
                (p.north_m, p.east_m, p.base_up_m, p.size_x_m, p.size_y_m, p.height_m, p.yaw_deg),
                p.color_rgb,
                encode_instance(o.object_id, p.part_index),
            )
            for k, o in enumerate(objects)
            for p in o.primitives
            if p.kind == kind
        ]
        ranks, params, colors, ids = (np.array(col) for col in zip(*rows, strict=True))
        t_vertices, t_normals, t_tris = templates[kind]().indexed()
        pos, nrm = _place(t_vertices, t_normals, params.astype(np.float64))
        n, nv = pos.shape[:2]
        tris = (t_tris[None] + (offset + nv * np.arange(n))[:, None, None]).reshape(-1, 3)
        parts.append(
            (
                pos.reshape(-1, 3),
                nrm.reshape(-1, 3),
                np.repeat(colors.astype(np.uint8), nv, axis=0),
                np.repeat(ids.astype(np.int32), nv),
                tris,
                np.repeat(ranks, nv),
                np.repeat(ranks, len(t_tris)),
            )
        )
        offset += n * nv
    vertices, normals, colors, ids, tris, vertex_rank, tri_rank = (
        np.concatenate(column) for column in zip(*parts, strict=True)
    )
    # Reorder vertices and triangles by object rank so that each object is one contiguous range.
    vertex_order = np.argsort(vertex_rank, kind="stable")
    new_index = np.empty_like(vertex_order)
    new_index[vertex_order] = np.arange(len(vertex_order))
    tri_order = np.argsort(tri_rank, kind="stable")
    return _Block(
        vertices[vertex_order],
        normals[vertex_order],
        colors[vertex_order],
        ids[vertex_order],
        new_index[tris[tri_order]],
        tri_rank[tri_order],
    )


@dataclass(frozen=True, slots=True)
class _HeightField:
    """Terrain vertices: the cell centres plus a ring on the grid's outer edge (edge heights)."""

    north: F64  # (R+2,)
    east: F64  # (C+2,)
    heights: F64  # (R+2, C+2)
    normals: F64  # (R+2, C+2, 3) NED, from the full-resolution heights

    @staticmethod
    def of(terrain: Terrain) -> _HeightField:
        heights = np.asarray(terrain.heights_up_m, dtype=np.float64)
        rows, cols = heights.shape
        cell = terrain.cell_m

        def axis(origin: float, n: int) -> F64:
            return np.concatenate([[origin], origin + (np.arange(n) + 0.5) * cell, [origin + n * cell]])

        north, east = axis(terrain.origin_north_m, rows), axis(terrain.origin_east_m, cols)
        h = np.pad(heights, 1, mode="edge")
        dh_dn, dh_de = np.gradient(h, north, east)
        normals = np.stack([-dh_dn, -dh_de, -np.ones_like(h)], axis=-1)
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        return _HeightField(north, east, h, normals)

    def points(self, i: I64, j: I64) -> F64:
        return np.stack([self.north[i], self.east[j], -self.heights[i, j]], axis=-1)

    def coarse_error_m(self, ii: I64, jj: I64) -> float:
        """Largest height difference, at the fine vertices, between the fine surface and the one
        triangulated on the vertex lines ``ii`` x ``jj`` (same diagonal as the fine quads)."""
        fi, fj = np.arange(ii[0], ii[-1] + 1), np.arange(jj[0], jj[-1] + 1)
        k = np.clip(np.searchsorted(ii, fi, side="right") - 1, 0, len(ii) - 2)
        m = np.clip(np.searchsorted(jj, fj, side="right") - 1, 0, len(jj) - 2)
        a = ((self.north[fi] - self.north[ii[k]]) / (self.north[ii[k + 1]] - self.north[ii[k]]))[:, None]
        b = ((self.east[fj] - self.east[jj[m]]) / (self.east[jj[m + 1]] - self.east[jj[m]]))[None, :]
        h = self.heights
        h00, h10 = h[np.ix_(ii[k], jj[m])], h[np.ix_(ii[k + 1], jj[m])]
        h11, h01 = h[np.ix_(ii[k + 1], jj[m + 1])], h[np.ix_(ii[k], jj[m + 1])]
        approx = np.where(
            a >= b, h00 + a * (h10 - h00) + b * (h11 - h10), h00 + b * (h01 - h00) + a * (h11 - h01)
        )
        return float(np.abs(approx - h[np.ix_(fi, fj)]).max())

    def grid_block(self, ii: I64, jj: I64, unit: int) -> _Block:
        """Two triangles per quad of the vertex lines ``ii`` x ``jj`` (shared vertices)."""
        vi, vj = np.meshgrid(ii, jj, indexing="ij")
        local = np.arange(vi.size).reshape(vi.shape)
        quads = np.stack([local[:-1, :-1], local[1:, :-1], local[1:, 1:], local[:-1, 1:]], axis=-1)
        normals = self.normals[vi, vj].reshape(-1, 3)
        return self._block(self.points(vi.ravel(), vj.ravel()), normals, quads, unit)

    def skirt_block(self, i: I64, j: I64, depth_m: float, unit: int) -> _Block:
        """A vertical strip hanging ``depth_m`` below the polyline of vertices (i, j)."""
        top = self.points(i, j)
        n = len(top)
        vertices = np.concatenate([top, top + np.array([0.0, 0.0, depth_m])])
        normals = np.concatenate([self.normals[i, j]] * 2)
        k = np.arange(n - 1)
        quads = np.stack([k, k + 1, n + k + 1, n + k], axis=-1)
        # Both windings: a crack may be looked into from either tile.
        return self._block(vertices, normals, np.concatenate([quads, quads[:, ::-1]]), unit, two_sided=True)

    @staticmethod
    def _block(
        vertices: F64, normals: F64, quads: npt.NDArray[np.int64], unit: int, two_sided: bool = False
    ) -> _Block:
        tris = _quads_to_triangles(quads.reshape(-1, 4))
        return _Block(
            vertices,
            normals,
            np.zeros((len(vertices), 3), np.uint8),
            np.full(len(vertices), TERRAIN_LOOKUP, np.int32),
            tris,
            np.full(len(tris), unit, np.int64),
            two_sided,
        )


def _vertex_lines(lo: int, hi: int, step: int) -> I64:
    """Vertex indices lo, lo+step, ... and always hi."""
    return np.unique(np.concatenate([np.arange(lo, hi, step), [hi]])).astype(np.int64)


def _terrain_blocks(terrain: Terrain, config: RenderConfig) -> list[_Block]:
    """Height-field triangles through the cell centres (plus the outer edge ring), tile by tile.

    Each tile is triangulated at the coarsest step (tile size, halved down to 1 cell) whose surface
    stays within ``terrain_tolerance_m`` of the full-resolution one; where neighbouring tiles differ in
    step a skirt closes the crack. One cull unit per tile, numbered from 0.
    """
    field = _HeightField.of(terrain)
    size, tol = config.terrain_tile_cells, config.terrain_tolerance_m
    steps = [size >> k for k in range(size.bit_length()) if size >> k >= 1]
    n_i, n_j = len(field.north) - 1, len(field.east) - 1  # quads per axis
    tiles: dict[tuple[int, int], tuple[I64, I64, int]] = {}
    for ti, i0 in enumerate(range(0, n_i, size)):
        for tj, j0 in enumerate(range(0, n_j, size)):
            i1, j1 = min(i0 + size, n_i), min(j0 + size, n_j)
            for step in steps:
                ii, jj = _vertex_lines(i0, i1, step), _vertex_lines(j0, j1, step)
                if step == 1 or field.coarse_error_m(ii, jj) <= tol:
                    tiles[ti, tj] = (ii, jj, step)
                    break

    blocks = []
    for unit, ((ti, tj), (ii, jj, step)) in enumerate(tiles.items()):
        blocks.append(field.grid_block(ii, jj, unit))
        sides = {
            (ti - 1, tj): (np.full_like(jj, ii[0]), jj),
            (ti + 1, tj): (np.full_like(jj, ii[-1]), jj),
            (ti, tj - 1): (ii, np.full_like(ii, jj[0])),
            (ti, tj + 1): (ii, np.full_like(ii, jj[-1])),
        }
        for neighbour, (li, lj) in sides.items():
            if neighbour in tiles and tiles[neighbour][2] != step:
                blocks.append(field.skirt_block(li, lj, config.terrain_skirt_m, unit))
    return blocks


def _terrain_lookup(t: Terrain) -> TerrainLookup:
    surface = np.asarray(t.surface, dtype=np.int32)
    if surface.size and (surface.min() < 0 or surface.max() >= PARTS_PER_OBJECT):
        raise ValueError(f"terrain surface indices must be in [0, {PARTS_PER_OBJECT})")
    rows, cols = surface.shape
    return TerrainLookup(
        grid=GridMap(t.origin_north_m, t.origin_east_m, t.cell_m, rows, cols),
        instance_ids=encode_instance(TERRAIN_OBJECT_ID, 0) + surface,
        colors_rgb=np.ascontiguousarray(np.asarray(t.colors_rgb, dtype=np.uint8)),
    )


def build_scene_mesh(scene: SceneLike, config: RenderConfig) -> SceneMesh:
    """Triangulate the terrain and every primitive of ``scene`` (vectorised; once per scene)."""
    blocks = _terrain_blocks(scene.terrain, config)
    n_tiles = int(blocks[-1].unit[-1]) + 1
    objects = _object_block(tuple(scene.objects), config)
    if objects is not None:
        blocks.append(dataclasses.replace(objects, unit=objects.unit + n_tiles))
    offsets = np.cumsum([0] + [len(b.vertices) for b in blocks[:-1]])
    vertices = np.concatenate([b.vertices for b in blocks])
    triangles = np.concatenate(
        [
            (b.triangles if b.two_sided else _front_facing(b.vertices, b.normals, b.triangles)) + off
            for b, off in zip(blocks, offsets, strict=True)
        ]
    )
    tri_unit = np.concatenate([b.unit for b in blocks])

    # Units are contiguous by construction; only units that own triangles exist.
    _, first_tri, tri_count = np.unique(tri_unit, return_index=True, return_counts=True)
    corners = vertices[triangles]
    lo = np.minimum.reduceat(corners.min(axis=1), first_tri, axis=0)
    hi = np.maximum.reduceat(corners.max(axis=1), first_tri, axis=0)
    return SceneMesh(
        vertices_ned=np.ascontiguousarray(vertices, dtype=np.float32),
        normals_ned=np.ascontiguousarray(np.concatenate([b.normals for b in blocks]), dtype=np.float32),
        colors_rgb=np.ascontiguousarray(np.concatenate([b.colors for b in blocks])),
        instance_ids=np.concatenate([b.ids for b in blocks]).astype(np.int32),
        triangles=np.ascontiguousarray(triangles, dtype=np.int32),
        unit_first=first_tri.astype(np.int64),
        unit_count=tri_count.astype(np.int64),
        unit_center_ned=0.5 * (lo + hi),
        unit_radius_m=0.5 * np.linalg.norm(hi - lo, axis=-1),
        terrain=_terrain_lookup(scene.terrain),
        terrain_units=n_tiles,
    )
