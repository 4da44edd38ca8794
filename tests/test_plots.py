"""Preview images say what they show: each is titled with its scene and view, the depth views carry a
colour bar and the map a legend; a scene that cannot be generated is refused in one line."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from companion.cli import main
from sim.figures import Figure, LegendEntry, colour_bar, legend_strip, titled, vstack
from sim.world.generator import SCENE_KINDS
from sim.world.preview import write_preview


def test_an_unknown_scene_kind_is_refused_with_the_known_kinds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "prev"
    assert main(["world", "preview", "--seed", "2", "--kind", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    known = ", ".join(sorted(SCENE_KINDS))
    assert err == f"error: world preview --kind nope: unknown scene kind; known kinds: {known}"
    assert not out.exists(), "refused before anything is written"


def test_a_negative_seed_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "preview", "--seed", "-3", "--out", str(tmp_path / "prev")]) == 2
    err = capsys.readouterr().err.strip()
    # One line naming the flag and the value, whether argparse or the preview refuses it.
    assert err.startswith("error:") and "\n" not in err and "--seed" in err and "-3" in err


def test_a_title_goes_above_the_image_and_is_recorded() -> None:
    body = np.full((50, 200, 3), 255, np.uint8)
    fig = titled(body, "scene 2 (farm) front RGB")
    assert fig.texts == ["scene 2 (farm) front RGB"] and fig.height == 74
    assert np.array_equal(fig.image[24:], body), "the image itself is untouched"
    assert fig.image[:24].min() < 100, "the title is drawn"


def test_stacked_figures_keep_words_and_shift_marks() -> None:
    a = Figure(np.zeros((10, 30, 3), np.uint8), marks={"a": (0, 0, 9, 9)})
    b = Figure(np.zeros((20, 40, 3), np.uint8), marks={"b": (1, 2, 3, 4)})
    bar = colour_bar("depth", 120, cv2.COLORMAP_VIRIDIS, ((0.0, "100 m"), (1.0, "0 m")))
    legend = legend_strip([LegendEntry("start", "circle", (0, 255, 0))], 120)
    fig = vstack([a, b, bar, legend])
    assert fig.width == 120 and fig.marks == {"a": (0, 0, 9, 9), "b": (1, 12, 3, 14)}
    assert fig.colorbars == ["depth"] and fig.legend == ["start"]
    assert {"depth", "100 m", "0 m", "start"} <= set(fig.texts)


@pytest.mark.render
def test_every_preview_image_is_titled(tmp_path: Path) -> None:
    written = write_preview(2, tmp_path, kind="farm")
    titles = {p.name: t for p, t in written.items()}
    assert titles["front_rgb.png"] == "scene 2 (farm) front RGB"
    assert titles["down_depth.png"] == "scene 2 (farm) down depth"
    assert titles["left_ids.png"] == "scene 2 (farm) left instance ids"
    assert titles["top_down.png"].startswith("scene 2 (farm) from above, north up")
    rgb, depth, ids = (cv2.imread(str(tmp_path / f"front_{k}.png")) for k in ("rgb", "depth", "ids"))
    for img in (rgb, depth, ids):
        assert img is not None and img[:24].min() < 100, "a dark title on the white strip"
    assert depth.shape[0] > ids.shape[0], "the depth view has its colour bar below"
