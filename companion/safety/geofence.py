"""The search-area geofence: a horizontal polygon in world NED plus an altitude band above ground."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt


class Geofence:
    """A simple polygon of (north_m, east_m) vertices, either winding, and an AGL altitude band.

    ``clearance_m`` is the signed horizontal distance to the polygon boundary (positive inside), so
    ``contains(..., margin_m)`` means "inside, at least ``margin_m`` from every edge".
    """

    def __init__(
        self,
        vertices_ne: Sequence[tuple[float, float]],
        min_altitude_agl_m: float,
        max_altitude_agl_m: float,
    ) -> None:
        self.vertices_ne: tuple[tuple[float, float], ...] = tuple(
            (float(n), float(e)) for n, e in vertices_ne
        )
        if len(self.vertices_ne) < 3:
            raise ValueError(f"a geofence needs at least 3 vertices, got {len(self.vertices_ne)}")
        if not 0.0 <= min_altitude_agl_m < max_altitude_agl_m:
            raise ValueError(
                f"altitude band must satisfy 0 <= min < max, got ({min_altitude_agl_m}, {max_altitude_agl_m})"
            )
        self.min_altitude_agl_m = float(min_altitude_agl_m)
        self.max_altitude_agl_m = float(max_altitude_agl_m)
        # Plain floats: fences have a handful of edges, where numpy's per-call cost dominates.
        verts = self.vertices_ne
        self._edges: tuple[tuple[float, float, float, float, float], ...] = tuple(
            (an, ae, bn - an, be - ae, (bn - an) ** 2 + (be - ae) ** 2)
            for (an, ae), (bn, be) in zip(verts, verts[1:] + verts[:1], strict=True)
        )
        # The same edges as columns of shape (edges, 1), for the vectorised point test.
        self._edge_columns = tuple(np.array(column)[:, None] for column in zip(*self._edges, strict=True))
        if any(e[4] <= 0.0 for e in self._edges):
            raise ValueError("geofence vertices must be distinct (zero-length edge)")
        twice_area = sum(an * (ae + de) - (an + dn) * ae for an, ae, dn, de, _ in self._edges)
        if abs(twice_area) <= 1e-9:
            raise ValueError("geofence polygon has zero area")
        # Interior lies to the left of each edge for a counter-clockwise (north, east) winding.
        sign = 1.0 if twice_area > 0 else -1.0
        self._inward = tuple(
            (-sign * de / math.sqrt(l2), sign * dn / math.sqrt(l2)) for _, _, dn, de, l2 in self._edges
        )
        turns = [
            e0[2] * e1[3] - e0[3] * e1[2]
            for e0, e1 in zip(self._edges, self._edges[1:] + self._edges[:1], strict=True)
        ]
        self.is_convex = all(t * sign >= 0.0 for t in turns)
        """Convex fences allow the fast segment test (ends inside with margin suffice)."""

    @classmethod
    def box(
        cls,
        center_north_m: float,
        center_east_m: float,
        half_extent_m: float,
        min_altitude_agl_m: float,
        max_altitude_agl_m: float,
    ) -> Geofence:
        """The UAV-ON search area: a square of +/- ``half_extent_m`` around a centre."""
        if half_extent_m <= 0:
            raise ValueError(f"half_extent_m must be positive, got {half_extent_m}")
        n, e, h = center_north_m, center_east_m, half_extent_m
        return cls(
            ((n - h, e - h), (n - h, e + h), (n + h, e + h), (n + h, e - h)),
            min_altitude_agl_m,
            max_altitude_agl_m,
        )

    def __repr__(self) -> str:
        return (
            f"Geofence(vertices_ne={self.vertices_ne!r}, min_altitude_agl_m={self.min_altitude_agl_m}, "
            f"max_altitude_agl_m={self.max_altitude_agl_m})"
        )

    # ---- points ----------------------------------------------------------------------------------

    def _nearest_edge(self, north_m: float, east_m: float) -> tuple[float, int, float, float]:
        """(distance, edge index, closest north, closest east) of the nearest boundary point."""
        best = (math.inf, 0, 0.0, 0.0)
        for k, (an, ae, dn, de, l2) in enumerate(self._edges):
            t = min(1.0, max(0.0, ((north_m - an) * dn + (east_m - ae) * de) / l2))
            cn, ce = an + t * dn, ae + t * de
            d = math.hypot(north_m - cn, east_m - ce)
            if d < best[0]:
                best = (d, k, cn, ce)
        return best

    def _inside(self, north_m: float, east_m: float) -> bool:
        # Even-odd rule: count the edges crossed by a ray towards +east.
        inside = False
        for an, ae, dn, de, _ in self._edges:
            if (an > north_m) != (an + dn > north_m) and east_m < ae + (north_m - an) * de / dn:
                inside = not inside
        return inside

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """Signed horizontal distance to the boundary: positive inside, negative outside."""
        d = self._nearest_edge(north_m, east_m)[0]
        return d if self._inside(north_m, east_m) else -d

    def contains(self, north_m: float, east_m: float, margin_m: float = 0.0) -> bool:
        """Inside the polygon and at least ``margin_m`` from its boundary."""
        if margin_m <= 0.0 and self._inside(north_m, east_m):
            return True  # the distance to the boundary is never negative: skip computing it
        return self.clearance_m(north_m, east_m) >= margin_m

    def contains_points(
        self, north_m: npt.NDArray[np.float64], east_m: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.bool_]:
        """``contains(n, e)`` (margin 0) of many points at once, elementwise the same answers: the same
        float operations as the scalar rules, vectorised over edges x points."""
        shape = np.shape(north_m)
        n, e = np.ravel(north_m), np.ravel(east_m)
        an, ae, dn, de, l2 = self._edge_columns
        with np.errstate(divide="ignore", invalid="ignore"):
            crossed = ((an > n) != (an + dn > n)) & (e < ae + (n - an) * de / dn)
        inside = np.logical_xor.reduce(crossed, axis=0)
        outside = ~inside
        if outside.any():
            # Outside, margin 0 still admits the boundary itself: distance exactly 0 to the closest
            # point of an edge; t is Python's min(1, max(0, t)) of ``_nearest_edge`` (signed zeros too).
            n, e = n[outside], e[outside]
            t = ((n - an) * dn + (e - ae) * de) / l2
            t = np.where(t > 0.0, t, 0.0)
            t = np.where(t < 1.0, t, 1.0)
            on_edge = (n - (an + t * dn) == 0.0) & (e - (ae + t * de) == 0.0)
            inside[outside] = on_edge.any(axis=0)
        return inside.reshape(shape)

    def inward_direction_ne(self, north_m: float, east_m: float) -> tuple[float, float]:
        """Unit (north, east) direction in which the clearance grows fastest: away from the nearest
        boundary point when inside, towards it when outside (the inward normal on the boundary)."""
        d, k, cn, ce = self._nearest_edge(north_m, east_m)
        if d <= 1e-9:
            return self._inward[k]
        sign = 1.0 if self._inside(north_m, east_m) else -1.0
        return sign * (north_m - cn) / d, sign * (east_m - ce) / d

    # ---- segments --------------------------------------------------------------------------------

    def _segment_edge_distance(self, start_ne: tuple[float, float], end_ne: tuple[float, float]) -> float:
        """Smallest distance between the segment and any edge (0 where they touch or cross)."""
        pn, pe = start_ne
        qn, qe = end_ne
        sn, se = qn - pn, qe - pe
        s2 = sn * sn + se * se
        best = min(self._nearest_edge(pn, pe)[0], self._nearest_edge(qn, qe)[0])
        for an, ae, dn, de, _ in self._edges:
            o1 = dn * (pe - ae) - de * (pn - an)
            o2 = dn * (qe - ae) - de * (qn - an)
            o3 = sn * (ae - pe) - se * (an - pn)
            o4 = sn * (ae + de - pe) - se * (an + dn - pn)
            if o1 * o2 < 0.0 and o3 * o4 < 0.0:
                return 0.0
            if s2 > 0.0:
                # Edge ends close to the segment's interior (every vertex starts one edge).
                t = min(1.0, max(0.0, ((an - pn) * sn + (ae - pe) * se) / s2))
                best = min(best, math.hypot(an - pn - t * sn, ae - pe - t * se))
        return best

    def segment_inside(
        self, start_ne: tuple[float, float], end_ne: tuple[float, float], margin_m: float = 0.0
    ) -> bool:
        """Both ends and every point of the segment inside, at least ``margin_m`` from the boundary."""
        if not (self.contains(*start_ne, margin_m) and self.contains(*end_ne, margin_m)):
            return False
        if self.is_convex:
            # The inward offset of a convex polygon is convex: it holds the segment between two ends.
            return True
        # Ends inside and no edge touched means the whole segment is inside (the boundary is closed);
        # its clearance is then its distance to the nearest edge.
        return self._segment_edge_distance(start_ne, end_ne) >= max(margin_m, 1e-12)
