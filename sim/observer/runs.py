"""An instance-id image as runs of equal ids, for the per-frame queries of the observer.

A rendered frame is a few large regions (sky, terrain surfaces, objects), so its rows split into a
few hundred runs of equal ids where it has tens of thousands of pixels. Pixel counts, bounding boxes
and the pixel nearest a region's centroid are answered from the runs, with the same results as
from the pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True, slots=True)
class Region:
    """The pixels of one id range: its pixel nearest the centroid and its bounding box (inclusive)."""

    nearest: tuple[int, int]
    """(row, col) of the pixel nearest the centroid; among equally near ones the first in row-major order."""
    rows: tuple[int, int]
    """First and last row of the box."""
    cols: tuple[int, int]
    """First and last column of the box."""


@dataclass(frozen=True, slots=True)
class IdRuns:
    """Maximal runs of equal ids within each row of an id image, in row-major order."""

    width: int
    starts: IntArray
    """Flat (row-major) index of each run's first pixel."""
    lengths: IntArray
    values: npt.NDArray[np.int32]

    @staticmethod
    def of(ids: npt.NDArray[np.int32]) -> IdRuns:
        """The runs of a 2-D id image."""
        flat = ids.ravel()
        new = np.empty(flat.size, dtype=bool)
        np.not_equal(flat[1:], flat[:-1], out=new[1:])
        new[:: max(ids.shape[1], 1)] = True  # runs end with their row
        starts = np.flatnonzero(new)
        return IdRuns(
            width=ids.shape[1],
            starts=starts,
            lengths=np.concatenate((starts[1:], [flat.size])) - starts,
            values=flat[starts],
        )

    def counts(self, minlength: int) -> IntArray:
        """Pixels per id: ``np.bincount(ids.ravel(), minlength=minlength)``."""
        # Float weights add whole numbers below 2**53 exactly, so the counts are exact.
        return np.bincount(self.values, weights=self.lengths, minlength=minlength).astype(np.intp)

    def region(self, first: int, stop: int) -> Region:
        """The pixels with ids in [first, stop) (there must be some).

        The nearest pixel is the one of the plain computation over every pixel of the region, in
        box coordinates: ``argmin((r - mean_r) ** 2 + (c - mean_c) ** 2)`` with the same float
        operations. It is taken over at most two pixels of each run, those nearest the centroid's
        column on either side of it: any other pixel of a run is at least one column farther than
        one of these, far beyond rounding, so it is neither the nearest nor tied with it.
        """
        sel = (self.values >= first) & (self.values < stop)
        lengths = self.lengths[sel]
        rows, c_first = np.divmod(self.starts[sel], self.width)
        c_last = c_first + lengths - 1
        r0, r1 = int(rows[0]), int(rows[-1])
        c0, c1 = int(c_first.min()), int(c_last.max())
        rows, c_first, c_last = rows - r0, c_first - c0, c_last - c0
        n = int(lengths.sum())
        # Integer sums are exact, so these are the float means of the pixels' rows and columns
        # (a run's columns add up to length * (first + last) / 2).
        mean_r = int(lengths @ rows) / n
        mean_c = int(lengths @ (c_first + c_last)) // 2 / n
        k = int(mean_c)
        # Per run, its pixels nearest column k (at or left of the centroid) and k + 1 (right of it);
        # the same pixel twice when the run lies on one side. Row-major order is run by run.
        cols = np.minimum(np.maximum(np.array([k, k + 1]), c_first[:, None]), c_last[:, None])
        run, side = divmod(int((((rows - mean_r) ** 2)[:, None] + (cols - mean_c) ** 2).argmin()), 2)
        return Region(nearest=(int(rows[run]) + r0, int(cols[run, side]) + c0), rows=(r0, r1), cols=(c0, c1))
