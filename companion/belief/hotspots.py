"""Pieces of the hotspot interface of `eq:belief_hotspots`: the explored region behind the penalty and
direction-binned non-maximum suppression."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from companion.geometry import GridMap


class ExploredRegion:
    """Cells whose centres lie within ``radius_m`` of any visited position."""

    def __init__(self, grid: GridMap, radius_m: float) -> None:
        self.grid = grid
        self.radius_m = radius_m
        self.mask = np.zeros(grid.shape, dtype=bool)
        reach = math.ceil(radius_m / grid.resolution_m) + 1
        offsets = np.arange(-reach, reach + 1)
        di, dj = np.meshgrid(offsets, offsets, indexing="ij")
        self._di, self._dj = di.ravel(), dj.ravel()

    def mark(self, north_m: float, east_m: float) -> None:
        ci, cj = self.grid.world_to_cell(north_m, east_m)
        i, j = self._di + int(ci), self._dj + int(cj)
        keep = self.grid.in_bounds(i, j)
        i, j = i[keep], j[keep]
        cell_n, cell_e = self.grid.cell_to_world(i, j)
        near = np.hypot(cell_n - north_m, cell_e - east_m) <= self.radius_m
        self.mask[i[near], j[near]] = True


def sector_of(bearing_deg: npt.ArrayLike, sectors: int) -> npt.NDArray[np.intp]:
    """Sector of bearings relative to the heading: sector 0 is centred ahead, indices grow to the right."""
    return np.floor(np.asarray(bearing_deg) * (sectors / 360.0) + 0.5).astype(np.intp) % sectors


def sector_winners(
    distance_m: npt.NDArray[np.floating],
    bearing_deg: npt.NDArray[np.floating],
    score: npt.NDArray[np.floating],
    sectors: int,
    k: int,
) -> npt.NDArray[np.intp]:
    """Direction-binned non-maximum suppression: the best candidate per bearing sector (ties: the
    nearer one, then the first), then the ``k`` best sectors, best first. Returns candidate indices.

    Linear in the number of candidates (per-sector reductions; only the winners are sorted).
    """
    if score.size == 0:
        return np.empty(0, dtype=np.intp)
    sector = sector_of(bearing_deg, sectors)
    # ufunc.at is only fast without casting: reduce in the dtype of the values.
    best_score = np.full(sectors, -np.inf, dtype=score.dtype)
    np.maximum.at(best_score, sector, score)
    top = score == best_score[sector]
    nearest = np.full(sectors, np.inf, dtype=distance_m.dtype)
    np.minimum.at(nearest, sector, np.where(top, distance_m, distance_m.dtype.type(np.inf)))
    winners = np.flatnonzero(top & (distance_m == nearest[sector]))
    _, first = np.unique(sector[winners], return_index=True)
    winners = winners[first]
    return winners[np.lexsort((distance_m[winners], -score[winners]))][:k]
