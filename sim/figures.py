"""The small OpenCV figure kit the world preview and the benchmark report share (no plotting
dependency): a :class:`Figure` keeps every word drawn on it and the boxes of its marks, so a caller or a
test reads what a figure says without OCR, and titles, legends and colour bars look alike everywhere.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
BGR = tuple[int, int, int]
BLACK: BGR = (0, 0, 0)
WHITE: BGR = (255, 255, 255)
START_BGR: BGR = (0, 255, 0)
TARGET_BGR: BGR = (0, 0, 255)
END_BGR: BGR = (255, 0, 255)
BOX_BGR: BGR = (255, 255, 255)
NO_DATA_BGR: BGR = (60, 60, 60)
"""Ground outside the generated terrain, cells outside a belief grid."""

Swatch = Literal["line", "circle", "star", "cross", "box", "fill"]
Box = tuple[int, int, int, int]
"""x0, y0, x1, y1 in pixels, inclusive."""


@dataclass(slots=True)
class Figure:
    """An OpenCV image (BGR) and what it shows: each text drawn on it, its legend entries, the labels
    of its colour bars and named boxes of its marks (bars, intervals)."""

    image: np.ndarray
    texts: list[str] = field(default_factory=list)
    legend: list[str] = field(default_factory=list)
    colorbars: list[str] = field(default_factory=list)
    marks: dict[str, Box] = field(default_factory=dict)

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    def text(
        self, text: str, org: tuple[int, int], scale: float = 0.45, colour: BGR = BLACK, thickness: int = 1
    ) -> None:
        """Draw ``text`` with its baseline's left end at ``org`` and record it."""
        cv2.putText(self.image, text, org, FONT, scale, colour, thickness, cv2.LINE_AA)
        self.texts.append(text)

    def take_words(self, other: Figure, dx: int = 0, dy: int = 0) -> None:
        """Adopt ``other``'s words and marks, its marks shifted by (dx, dy)."""
        self.texts += other.texts
        self.legend += other.legend
        self.colorbars += other.colorbars
        for name, (x0, y0, x1, y1) in other.marks.items():
            self.marks[name] = (x0 + dx, y0 + dy, x1 + dx, y1 + dy)

    def save(self, path: Path) -> Path:
        if not cv2.imwrite(str(path), self.image):
            raise OSError(f"could not write {path}")
        return path


def text_width(text: str, scale: float, thickness: int = 1) -> int:
    return int(cv2.getTextSize(text, FONT, scale, thickness)[0][0])


def fit_scale(text: str, width_px: int, scale: float = 0.5, smallest: float = 0.3) -> float:
    """The largest font scale up to ``scale`` at which ``text`` fits ``width_px``; ``smallest`` at
    least (a longer text runs off the edge rather than shrinking past reading)."""
    w = text_width(text, scale)
    return scale if w <= width_px else max(smallest, scale * width_px / w)


def _stack(figs: Sequence[Figure], axis: int) -> Figure:
    """Figures along ``axis`` (0: down, 1: right), aligned top-left and padded with white."""
    along = [f.height if axis == 0 else f.width for f in figs]
    across = max(f.width if axis == 0 else f.height for f in figs)
    parts = []
    for f in figs:
        short = across - (f.width if axis == 0 else f.height)
        right, bottom = (short, 0) if axis == 0 else (0, short)
        parts.append(cv2.copyMakeBorder(f.image, 0, bottom, 0, right, cv2.BORDER_CONSTANT, value=WHITE))
    out = Figure(np.concatenate(parts, axis=axis))
    offset = 0
    for f, size in zip(figs, along, strict=True):
        out.take_words(f, *((0, offset) if axis == 0 else (offset, 0)))
        offset += size
    return out


def vstack(figs: Sequence[Figure]) -> Figure:
    return _stack(figs, 0)


def hstack(figs: Sequence[Figure]) -> Figure:
    return _stack(figs, 1)


def titled(fig: Figure | np.ndarray, title: str, strip_px: int = 24) -> Figure:
    """``fig`` under a white strip carrying ``title``; the image itself is left as drawn."""
    body = fig if isinstance(fig, Figure) else Figure(fig)
    strip = Figure(np.full((strip_px, body.width, 3), 255, np.uint8))
    strip.text(title, (6, strip_px - 7), fit_scale(title, body.width - 12))
    return vstack([strip, body])


@dataclass(frozen=True, slots=True)
class LegendEntry:
    label: str
    swatch: Swatch
    colour: BGR


def draw_target(img: np.ndarray, centre: tuple[int, int], size: int = 16) -> None:
    """The target: a red star outlined in white, visible on terrain and on any colour map."""
    cv2.drawMarker(img, centre, WHITE, cv2.MARKER_STAR, size, 4)
    cv2.drawMarker(img, centre, TARGET_BGR, cv2.MARKER_STAR, size, 2)


def draw_end_point(img: np.ndarray, centre: tuple[int, int], size: int = 12) -> None:
    """Where the episode ended: a magenta cross outlined in black."""
    cv2.drawMarker(img, centre, BLACK, cv2.MARKER_TILTED_CROSS, size, 4)
    cv2.drawMarker(img, centre, END_BGR, cv2.MARKER_TILTED_CROSS, size, 2)


def _draw_swatch(img: np.ndarray, entry: LegendEntry, centre: tuple[int, int]) -> None:
    """One legend symbol, drawn the way the figures draw what it stands for."""
    x, y = centre
    if entry.swatch == "line":
        cv2.line(img, (x - 9, y), (x + 9, y), entry.colour, 2, cv2.LINE_AA)
    elif entry.swatch == "circle":
        cv2.circle(img, centre, 5, entry.colour, 2, cv2.LINE_AA)
    elif entry.swatch == "star":
        draw_target(img, centre, 14)
    elif entry.swatch == "cross":
        draw_end_point(img, centre)
    else:
        cv2.rectangle(img, (x - 8, y - 6), (x + 8, y + 6), entry.colour, -1 if entry.swatch == "fill" else 1)


def legend_strip(entries: Sequence[LegendEntry], width_px: int) -> Figure:
    """The entries left to right on white, wrapping into rows of ``width_px``. Swatches sit on a
    grey chip, so white marks (the search box) show."""
    row_h, scale = 22, 0.42
    cells: list[tuple[int, int]] = []  # (x, row) of each entry
    x, row = 6, 0
    for e in entries:
        w = 30 + text_width(e.label, scale) + 16
        if x + w > width_px and x > 6:
            x, row = 6, row + 1
        cells.append((x, row))
        x += w
    fig = Figure(np.full(((row + 1) * row_h + 4, width_px, 3), 255, np.uint8))
    for e, (x, r) in zip(entries, cells, strict=True):
        y = r * row_h + row_h // 2 + 2
        cv2.rectangle(fig.image, (x, y - 9), (x + 22, y + 9), (150, 150, 150), -1)
        _draw_swatch(fig.image, e, (x + 11, y))
        fig.text(e.label, (x + 30, y + 5), scale)
        fig.legend.append(e.label)
    return fig


def colour_bar(
    label: str,
    width_px: int,
    colormap: int | None = None,
    ticks: Sequence[tuple[float, str]] = ((0.0, "0"), (0.5, "0.5"), (1.0, "1")),
) -> Figure:
    """A horizontal colour bar of the values 0..1 (``colormap`` an OpenCV colour map, None for
    grey), ``ticks`` (value, text) below it and ``label`` above."""
    bar_h, left, right, top = 12, 14, 18, 20
    fig = Figure(np.full((top + bar_h + 22, width_px, 3), 255, np.uint8))
    inner = width_px - left - right
    ramp = np.linspace(0, 255, inner).astype(np.uint8)[None, :]
    grey = cv2.cvtColor(ramp, cv2.COLOR_GRAY2BGR)
    strip = cv2.applyColorMap(ramp, colormap) if colormap is not None else grey
    fig.image[top : top + bar_h, left : left + inner] = np.repeat(strip, bar_h, axis=0)
    cv2.rectangle(fig.image, (left, top), (left + inner - 1, top + bar_h - 1), BLACK, 1)
    fig.text(label, (left, top - 6), fit_scale(label, width_px - left, 0.42))
    for v, tick in ticks:
        x = left + round(v * (inner - 1))
        cv2.line(fig.image, (x, top + bar_h), (x, top + bar_h + 4), BLACK, 1)
        w = text_width(tick, 0.38)
        fig.text(tick, (min(max(2, x - w // 2), width_px - w - 2), top + bar_h + 17), 0.38)  # inside
    fig.colorbars.append(label)
    return fig
