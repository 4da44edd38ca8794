"""Report figures: the belief layers are drawn north up, east right, like the trajectory over them."""

from __future__ import annotations

import numpy as np

from sim.bench.report import _layer_panel


def test_a_layer_is_drawn_north_up_and_east_right() -> None:
    rows, cols, size = 10, 20, 200
    values = np.zeros((rows, cols))
    values[rows - 1, 0] = 1.0  # the north-west corner cell (rows grow north, columns east)
    values[0, cols - 1] = 0.5  # the south-east corner cell
    img = _layer_panel(values, "", size_px=size)
    dark = img[size // 2, size // 2].sum()
    # A cell is 20 px high and 10 px wide: top-left and bottom-right lit, the other corners dark.
    assert img[10, 5].sum() > dark and img[size - 10, size - 5].sum() > dark
    assert img[10, size - 5].sum() == dark and img[size - 10, 5].sum() == dark
