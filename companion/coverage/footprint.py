"""Ground-plane observation footprints F^d and F^h from the depth views (`app:quadtree`).

* F^d (downward): the ground-plane region under the surfaces the down camera sees. It is the outline of
  the strided sample grid minus the quads that straddle a step in surface height or a pixel without
  a return, which is where occlusion shadows (ground hidden behind a wall edge) lie.
* F^h (horizontal): for every strided image column of a level view (a vertical plane through the
  camera, so one azimuth), the ground is seen from the nearest return out to the first occluder (or
  the farthest ground return, or the range cap), and again from the first ground return beyond the
  last occluder (rays passing over a low obstacle). Occlusion shadows and the ground between two
  occluders never count. An occluder is a return higher than a tolerance above ground level.

Footprints are polygons in world (north, east); ``rasterise`` fills them on a ``GridMap``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from companion.coverage.config import FootprintConfig
from companion.geometry import FloatArray, GridMap, depth_to_world_points
from companion.lru import Lru
from companion.types import CameraFrame, ViewSet

# OpenCV's fixed-point vertex format: coordinates carry this many fractional bits.
_CV_SHIFT = 4
# Adjacent cut strips filled in one even-odd pass leave one-pixel seams on shared edges; a 3x3
# dilation closes them (and errs towards less coverage).
_SEAM_KERNEL = np.ones((3, 3), np.uint8)


@dataclass(frozen=True, slots=True)
class Footprint:
    """A ground-plane region: filled polygons minus cut-out polygons, vertices as world (north, east)."""

    fill: tuple[FloatArray, ...] = ()
    """Polygons of shape (K, 2), each filled on its own (they may overlap)."""
    cut: tuple[FloatArray, ...] = ()
    """Polygons of shape (K, 2) removed after filling (occlusion shadows, pixels without a return);
    they are filled in one pass and must not overlap one another."""

    @staticmethod
    def box(north_min: float, north_max: float, east_min: float, east_max: float) -> Footprint:
        """An axis-aligned rectangle (a footprint known by construction, e.g. in tests and replays)."""
        corners = [[north_min, east_min], [north_min, east_max], [north_max, east_max], [north_max, east_min]]
        return Footprint(fill=(np.array(corners, dtype=np.float64),))

    def bounds(self) -> tuple[float, float, float, float] | None:
        """(north_min, north_max, east_min, east_max) of the filled polygons, None when empty."""
        if not self.fill:
            return None
        pts = np.concatenate(self.fill)
        return float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())

    def rasterise(self, grid: GridMap) -> npt.NDArray[np.uint8]:
        """1 where a cell of ``grid`` lies in the footprint, else 0 (shape ``grid.shape``).

        OpenCV fills boundary cells too: a polygon grows by up to one cell.
        """
        mask = np.zeros(grid.shape, np.uint8)
        if not self.fill:
            return mask
        # Vertices in OpenCV pixel-centre fixed point: a grid offset by half a cell at 1/2^shift the
        # resolution makes GridMap's own converter produce them.
        res = grid.resolution_m
        vertex_grid = GridMap(
            grid.origin_north_m + res / 2.0, grid.origin_east_m + res / 2.0, res / (1 << _CV_SHIFT), 0, 0
        )

        def to_cv(polys: tuple[FloatArray, ...]) -> list[npt.NDArray[np.int32]]:
            """All polygons converted at once, then split again."""
            stacked = np.concatenate(polys)
            i, j = vertex_grid.world_to_cell(stacked[:, 0], stacked[:, 1])
            vertices = np.stack([j, i], axis=-1).astype(np.int32)
            ends = np.cumsum([len(p) for p in polys]).tolist()
            return [vertices[a:b] for a, b in zip([0, *ends[:-1]], ends, strict=True)]

        # Fill polygons one by one: a single even-odd pass would punch holes where two overlap.
        for poly in to_cv(self.fill):
            cv2.fillPoly(mask, [poly], 1, lineType=cv2.LINE_8, shift=_CV_SHIFT)
        if self.cut:
            cut = np.zeros_like(mask)
            cv2.fillPoly(cut, to_cv(self.cut), 1, lineType=cv2.LINE_8, shift=_CV_SHIFT)
            mask[cv2.dilate(cut, _SEAM_KERNEL) > 0] = 0
        return mask


@dataclass(frozen=True, slots=True)
class DepthSamples:
    """The strided depth pixels of one view as world points (computed once, used by every footprint)."""

    frame: CameraFrame
    points: FloatArray
    """World NED points, shape (H', W', 3); pixels without a return lie at the clip range."""
    hit: npt.NDArray[np.bool_]
    """True where the pixel's ray met a surface."""

    @staticmethod
    def of(frame: CameraFrame, config: FootprintConfig) -> DepthSamples:
        """Sample ``frame`` on about ``config.depth_samples`` rows and columns (cached per frame: the
        agent's quadtree and the benchmark's metric one sample the same frames)."""
        stride = max(1, frame.depth_intrinsics.width // config.depth_samples)
        # A pose met again brings a new frame with the same images (sim.render keeps them).
        key = (frame.images_key(), stride)
        cached = _samples.get(key)
        if cached is not None:
            return cached
        points, hit = depth_to_world_points(frame, stride)
        points.setflags(write=False)
        hit.setflags(write=False)
        samples = DepthSamples(frame, points, hit)
        _samples.put(key, samples)
        return samples


_CACHE_SETS = 16
"""View sets whose samples and footprints are kept (a pose met again is met within 8 steps, mostly)."""
_samples: Lru[tuple[tuple[str, bool, int, int, bytes], int], DepthSamples] = Lru(4 * _CACHE_SETS)
"""Depth samples of the frames of the last view sets (about 1.5 MiB)."""


def ground_level_down_m(samples: list[DepthSamples], config: FootprintConfig) -> float | None:
    """Ground level (down_m): a high percentile of the returns' depth, None without returns."""
    downs = np.concatenate([s.points[s.hit, 2] for s in samples]) if samples else np.zeros(0)
    if not downs.size:
        return None
    k = round(config.ground_percentile / 100.0 * (downs.size - 1))
    return float(np.partition(downs, k)[k])


def downward_footprint(samples: DepthSamples, config: FootprintConfig) -> Footprint:
    """F^d: the ground-plane region under what the down camera sees, occlusion shadows removed."""
    ne, hit, down = samples.points[..., :2], samples.hit, samples.points[..., 2]
    if ne.shape[0] < 2 or ne.shape[1] < 2 or not hit.any():
        return Footprint()
    outline = np.concatenate([ne[0, :], ne[1:, -1], ne[-1, -2::-1], ne[-2:0:-1, 0]])
    # A step in surface height between neighbouring samples is an edge whose far side is in shadow.
    corners = np.stack([down[:-1, :-1], down[:-1, 1:], down[1:, 1:], down[1:, :-1]])
    corners_hit = hit[:-1, :-1] & hit[:-1, 1:] & hit[1:, 1:] & hit[1:, :-1]
    jump = corners.max(axis=0) - corners.min(axis=0) > config.shadow_step_m
    # Runs of cut quads along a sample row become one strip polygon (fewer polygons to fill).
    bad = np.zeros((corners_hit.shape[0], corners_hit.shape[1] + 2), np.int8)
    bad[:, 1:-1] = ~corners_hit | jump
    rows, starts = np.nonzero(np.diff(bad, axis=1) == 1)
    stops = np.nonzero(np.diff(bad, axis=1) == -1)[1]
    cut = tuple(
        np.concatenate([ne[r, a : b + 1], ne[r + 1, a : b + 1][::-1]])
        for r, a, b in zip(rows.tolist(), starts.tolist(), stops.tolist(), strict=True)
    )
    return Footprint(fill=(outline,), cut=cut)


def horizontal_footprint(
    samples: Sequence[DepthSamples], ground_down_m: float, config: FootprintConfig
) -> Footprint:
    """F^h of level views: per image column, the ground seen before the first occluder and beyond
    the last one. Views of one image size are processed as one batch; every run of adjacent seen
    columns gives one polygon.
    """
    return _horizontal_columns(samples, ground_down_m, config).footprint(config.horizontal_range_m)


@dataclass(frozen=True, slots=True)
class _Columns:
    """What F^h needs of one batch of level views, per (view, image column), before the range cap:
    everything but the cap, so that footprints that differ only in ``horizontal_range_m`` (the agent's,
    bounded by its target's size, and the benchmark's metric one) share it."""

    origin: FloatArray
    azimuth: FloatArray
    near: FloatArray
    """Nearest return."""
    far_ground: FloatArray
    """Farthest ground return (0 without one)."""
    first_occluder: FloatArray
    last_occluder: FloatArray
    """Last occluder before the farthest ground return (-inf without one)."""
    beyond_near: FloatArray
    """First ground return beyond the last occluder."""

    def fans(self, range_m: float) -> list[FloatArray]:
        """Fan polygons with the range cap; ground between two occluders is dropped (F^h errs
        towards less)."""
        reach = np.minimum(self.far_ground, range_m)
        before_far = np.minimum(reach, self.first_occluder)
        beyond = np.isfinite(self.last_occluder)
        polys: list[FloatArray] = []
        for v in range(len(self.origin)):
            o, a = self.origin[v], self.azimuth[v]
            polys += _fans(o, a, self.near[v], before_far[v], before_far[v] > self.near[v])
            polys += _fans(o, a, self.beyond_near[v], reach[v], beyond[v] & (reach[v] > self.beyond_near[v]))
        return polys


@dataclass(frozen=True, slots=True)
class _HorizontalColumns:
    """The ``_Columns`` of every image size among the level views."""

    groups: tuple[_Columns, ...]

    def footprint(self, range_m: float) -> Footprint:
        return Footprint(fill=tuple(p for group in self.groups for p in group.fans(range_m)))


def _horizontal_columns(
    samples: Sequence[DepthSamples], ground_down_m: float, config: FootprintConfig
) -> _HorizontalColumns:
    groups: dict[tuple[int, ...], list[DepthSamples]] = {}
    for s in samples:
        groups.setdefault(s.points.shape, []).append(s)
    return _HorizontalColumns(tuple(_columns(g, ground_down_m, config) for g in groups.values()))


def _columns(group: list[DepthSamples], ground_down_m: float, config: FootprintConfig) -> _Columns:
    """The per-column ranges of one batch of views of one image size."""
    pts = np.stack([s.points for s in group])  # (view, row, column, 3)
    hit = np.stack([s.hit for s in group])
    origin = np.stack([s.frame.tf_camera_to_world[:2, 3] for s in group])
    rel = pts[..., :2] - origin[:, None, None, :]
    dist = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    height_m = ground_down_m - pts[..., 2]
    occluder = hit & (height_m > config.ground_tolerance_m + config.ground_slope * dist)
    ground = hit & ~occluder
    far_ground = np.where(ground, dist, 0.0).max(axis=1)
    last_occluder = np.where(occluder & (dist < far_ground[:, None]), dist, -np.inf).max(axis=1)
    # A level view's image column lies in one vertical plane: one azimuth per column.
    azimuth = rel[:, rel.shape[1] // 2]
    azimuth = azimuth / np.maximum(np.linalg.norm(azimuth, axis=-1, keepdims=True), np.finfo(float).tiny)
    return _Columns(
        origin=origin,
        azimuth=azimuth,
        near=np.where(hit, dist, np.inf).min(axis=1),
        far_ground=far_ground,
        first_occluder=np.where(occluder, dist, np.inf).min(axis=1),
        last_occluder=last_occluder,
        beyond_near=np.where(ground & (dist > last_occluder[:, None]), dist, np.inf).min(axis=1),
    )


def _fans(
    origin: FloatArray, azimuth: FloatArray, near: FloatArray, far: FloatArray, seen: npt.NDArray[np.bool_]
) -> list[FloatArray]:
    """One polygon per run of adjacent seen columns, between the ``near`` and ``far`` radii."""
    if np.count_nonzero(seen) < 2:
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], seen.astype(np.int8), [0]])))
    polys = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start < 2:
            continue  # a lone column has no width
        outer = origin + far[start:stop, None] * azimuth[start:stop]
        inner = origin + near[start:stop, None] * azimuth[start:stop]
        polys.append(np.concatenate([outer, inner[::-1]]))
    return polys


def footprints(views: ViewSet, config: FootprintConfig) -> tuple[Footprint, Footprint]:
    """(F^d, F^h) of one view set; views missing from the set contribute nothing.

    Ground level comes from the downward view, or from the horizontal views when it has no return.
    A second call with the same images at the same poses and an equal configuration returns the same
    footprints: the benchmark's metric quadtree and the agent's integrate the same views, and a pose
    met again brings the images of its last render (sim.render keeps them). A call whose
    configuration differs only in ``horizontal_range_m`` reuses all but F^h's range cap.
    """
    frames = tuple(views.frames.items())
    key = views.images_key()
    # By value: the agent's configuration equals the metric one for most targets but is another object.
    done = _footprints_cache.get((key, config))
    if done is not None:
        return done[1]
    uncapped = config.model_copy(update={"horizontal_range_m": math.inf})
    shared = _parts_cache.get(key)
    if shared is None or shared[1] != uncapped:
        shared = (frames, uncapped, _shared_parts(views, config))
        _parts_cache.put(key, shared)
    result = _capped(shared[2], config.horizontal_range_m)
    # The entries hold their frames, so that no other image can take their images' ids.
    _footprints_cache.put((key, config), (frames, result))
    return result


_Frames = tuple[tuple[str, CameraFrame], ...]
_Parts = tuple[Footprint, _HorizontalColumns | None]
"""F^d and F^h's columns before the range cap (None without a ground level)."""
_ImagesKey = tuple[tuple[str, bool, int, int, bytes], ...]
_footprints_cache: Lru[tuple[_ImagesKey, FootprintConfig], tuple[_Frames, tuple[Footprint, Footprint]]] = Lru(
    2 * _CACHE_SETS  # two configurations per set: the agent's and the metric one
)
_parts_cache: Lru[_ImagesKey, tuple[_Frames, FootprintConfig, _Parts]] = Lru(_CACHE_SETS)


def _footprints(views: ViewSet, config: FootprintConfig) -> tuple[Footprint, Footprint]:
    """``footprints`` without the cache."""
    return _capped(_shared_parts(views, config), config.horizontal_range_m)


def _capped(parts: _Parts, range_m: float) -> tuple[Footprint, Footprint]:
    """(F^d, F^h) from ``_shared_parts``, F^h capped at ``range_m``."""
    f_down, columns = parts
    return f_down, (Footprint() if columns is None else columns.footprint(range_m))


def _shared_parts(views: ViewSet, config: FootprintConfig) -> _Parts:
    """F^d and F^h's columns before the range cap (None without a ground level)."""
    down_frame = views.frames.get(config.downward_view)
    down = DepthSamples.of(down_frame, config) if down_frame is not None else None
    horizontal = [
        DepthSamples.of(views.frames[name], config)
        for name in config.horizontal_views
        if name in views.frames
    ]
    f_down = downward_footprint(down, config) if down is not None else Footprint()
    ground = ground_level_down_m([down], config) if down is not None else None
    if ground is None:
        ground = ground_level_down_m(horizontal, config)
    if ground is None:
        return f_down, None
    return f_down, _horizontal_columns(horizontal, ground, config)
