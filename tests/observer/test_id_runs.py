"""IdRuns answers what a pass over every pixel of the id image would, exactly."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.observer.runs import IdRuns


def _by_pixels(
    ids: np.ndarray, first: int, stop: int
) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
    """The plain computation the observer did before: mask, box, nearest pixel to the centroid."""
    mask = (ids >= first) & (ids < stop)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])
    rr, cc = np.nonzero(mask[r0 : r1 + 1, c0 : c1 + 1])
    i = int(np.argmin((rr - rr.mean()) ** 2 + (cc - cc.mean()) ** 2))
    return (int(rr[i]) + r0, int(cc[i]) + c0), (r0, r1), (c0, c1)


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 24), st.integers(1, 24)),
    n_ids=st.integers(1, 5),
    blobby=st.booleans(),
)
def test_counts_and_regions_equal_the_pixelwise_ones(
    seed: int, shape: tuple[int, int], n_ids: int, blobby: bool
) -> None:
    rng = np.random.default_rng(seed)
    ids = rng.integers(0, n_ids, shape).astype(np.int32)
    if blobby:  # long runs, as rendered frames have
        ids = np.sort(ids, axis=1)
    runs = IdRuns.of(ids)
    np.testing.assert_array_equal(runs.counts(n_ids + 2), np.bincount(ids.ravel(), minlength=n_ids + 2))
    assert int(runs.lengths.sum()) == ids.size
    for first in range(n_ids):
        for stop in range(first + 1, n_ids + 1):
            if not ((ids >= first) & (ids < stop)).any():
                continue
            region = runs.region(first, stop)
            assert (region.nearest, region.rows, region.cols) == _by_pixels(ids, first, stop)
