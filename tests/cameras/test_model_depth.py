"""The ``model`` depth source on a tiny random Depth Anything checkpoint built offline (loaded with the
same ``from_pretrained(path, local_files_only=True)`` a real one uses), and the scale check."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from companion.cameras.depth import DepthImage
from companion.cameras.model_depth import (
    ScaleCheck,
    ScaleCheckConfig,
    TransformersMonocularDepth,
    choose_reference_agl_m,
    load_monocular_depth,
)
from companion.configbase import ConfigError
from companion.geometry import unit_rays, z_to_ray_factor
from companion.testing import Box, render_viewset
from companion.types import CameraIntrinsics, Pose

K64 = CameraIntrinsics.from_fov(64, 64, 90.0)


def ground_depth(k: CameraIntrinsics, height_m: float, pitch_down_deg: float = 90.0) -> np.ndarray:
    """Ray depth of flat ground ``height_m`` below a level camera pitched ``pitch_down_deg`` down;
    NaN where the ray misses the ground."""
    p = math.radians(pitch_down_deg)
    down = unit_rays(k) @ np.array([0.0, math.cos(p), math.sin(p)])
    with np.errstate(divide="ignore"):
        return np.where(down > 1e-6, height_m / down, np.nan).astype(np.float32)


def depth_image(depth: np.ndarray, k: CameraIntrinsics = K64) -> DepthImage:
    return DepthImage(depth_m=depth.astype(np.float32), intrinsics=k, timestamp_us=1)


def views_at(height_m: float) -> dict[str, DepthImage]:
    """A down view seeing flat ground at ``height_m`` and a front view of constant 30 m."""
    return {
        "down": depth_image(ground_depth(K64, height_m)),
        "front": depth_image(np.full((64, 64), 30.0, np.float32)),
    }


# --- the scale check (no torch) ---


def test_rescales_every_view_within_bounds() -> None:
    check = ScaleCheck(ScaleCheckConfig(max_rescale=1.5))
    out = check.check(views_at(10.0), "down", 12.0, "rangefinder")
    assert check.last is not None and check.last.factor == pytest.approx(1.2, rel=1e-4)
    assert all(img.trusted for img in out.values())
    np.testing.assert_allclose(out["down"].depth_m, ground_depth(K64, 12.0), rtol=1e-4)
    np.testing.assert_allclose(out["front"].depth_m, 36.0, rtol=1e-4)
    assert out["front"].note == "model depth 10.0 m vs 12.0 m above ground (rangefinder): rescaled by 1.20"
    assert out["down"].depth_m.dtype == np.float32


def test_marks_every_view_untrusted_beyond_bounds() -> None:
    out = ScaleCheck().check(views_at(3.1), "down", 12.0)
    for img in out.values():
        assert not img.trusted and np.isnan(img.depth_m).all() and img.depth_m.shape == (64, 64)
        assert img.note == "model depth 3.1 m vs 12.0 m above ground: scale 3.87 beyond 1.5; depth untrusted"
    # The bound holds both ways: a model reading too far is as lost as one reading too near.
    assert not ScaleCheck().check(views_at(19.0), "down", 12.0)["front"].trusted


@pytest.mark.parametrize(
    ("reference", "why"),
    [(None, "no reference height"), (float("nan"), "no reference height"), (0.3, "below 1.0 m")],
)
def test_untrusted_without_a_usable_reference(reference: float | None, why: str) -> None:
    out = ScaleCheck().check(views_at(12.0), "down", reference)
    assert all(not img.trusted and np.isnan(img.depth_m).all() for img in out.values())
    assert why in out["front"].note


def test_untrusted_when_the_centre_patch_has_too_few_readings() -> None:
    views = views_at(12.0)
    down = views["down"].depth_m.copy()
    down[24:40, 24:40] = np.nan  # the centre patch (20 % of 64 px: rows and columns 26..38)
    views["down"] = depth_image(down)
    out = ScaleCheck().check(views, "down", 12.0)
    assert not out["front"].trusted and "too little model depth" in out["front"].note
    assert not ScaleCheck().check({"front": views["front"]}, "down", 12.0)["front"].trusted


def test_a_pitched_down_camera_measures_height_not_slant_range() -> None:
    k = CameraIntrinsics.from_fov(64, 48, 60.0)
    check = ScaleCheck()
    down = depth_image(ground_depth(k, 12.0, pitch_down_deg=70.0), k)
    assert float(down.depth_m[24, 32]) == pytest.approx(12.0 / math.sin(math.radians(70.0)), rel=0.02)
    assert check.model_height_m(down, down_pitch_deg=70.0) == pytest.approx(12.0, rel=1e-3)
    out = check.check({"down": down}, "down", 12.0, down_pitch_deg=70.0)
    assert check.last is not None and check.last.factor == pytest.approx(1.0, abs=1e-3)
    assert out["down"].trusted


def test_an_untrusted_view_stays_untrusted_and_keeps_its_note() -> None:
    views = views_at(10.0)
    views["front"] = dataclasses.replace(views["front"], trusted=False, note="capture late")
    out = ScaleCheck().check(views, "down", 12.0)
    assert out["down"].trusted
    assert not out["front"].trusted and out["front"].note == "capture late"
    assert np.isnan(out["front"].depth_m).all()


def test_reference_prefers_the_rangefinder() -> None:
    assert choose_reference_agl_m(11.5, 12.0) == (11.5, "rangefinder")
    assert choose_reference_agl_m(None, 12.0) == (12.0, "altitude above home")
    assert choose_reference_agl_m(float("nan"), None) == (None, "none")


def test_ray_factor_is_the_formula() -> None:
    k = CameraIntrinsics(40, 30, 35.0, 33.0, 19.0, 16.0)
    u, v = np.meshgrid(np.arange(40) + 0.5, np.arange(30) + 0.5)
    expected = np.sqrt(1.0 + ((u - k.cx) / k.fx) ** 2 + ((v - k.cy) / k.fy) ** 2)
    np.testing.assert_allclose(z_to_ray_factor(k), expected, rtol=1e-6)


def test_the_module_imports_without_torch() -> None:
    code = (
        "import sys, companion.cameras.model_depth\n"
        "assert 'torch' not in sys.modules and 'transformers' not in sys.modules, 'torch imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# --- the model ---

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

from tests.vlm.tiny_depth_anything import build_tiny_depth_anything  # noqa: E402


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.set_num_threads(1)
    return build_tiny_depth_anything(tmp_path_factory.mktemp("depth_anything"))


@pytest.fixture(scope="module")
def model(checkpoint: Path) -> TransformersMonocularDepth:
    loaded = load_monocular_depth(str(checkpoint))
    assert isinstance(loaded, TransformersMonocularDepth)
    return loaded


def test_depth_has_the_frame_shape_and_is_finite_positive_float32(model: TransformersMonocularDepth) -> None:
    views = render_viewset(Pose(0.0, 0.0, -12.0, 0.0), size=64)
    for frame in views.frames.values():
        depth = model.estimate(frame.rgb, frame.rgb_intrinsics)
        assert depth.shape == (64, 64) and depth.dtype == np.float32
        assert np.isfinite(depth).all() and (depth > 0).all() and (depth <= 80.0 * math.sqrt(3) + 1e-3).all()
    # The output follows the intrinsics' size (the rig's depth resolution), not the RGB's.
    frame = views["front"]
    assert model.estimate(frame.rgb, frame.rgb_intrinsics.scaled(40, 40)).shape == (40, 40)
    with pytest.raises(ValueError, match="aspect"):
        model.estimate(frame.rgb, CameraIntrinsics.from_fov(64, 32, 90.0))


def test_a_batch_gives_what_single_images_give(model: TransformersMonocularDepth) -> None:
    views = render_viewset(Pose(0.0, 0.0, -12.0, 0.0), size=64)
    frames = list(views.frames.values())
    batch = model.estimate_many([f.rgb for f in frames], [f.rgb_intrinsics for f in frames])
    for frame, depth in zip(frames, batch, strict=True):
        np.testing.assert_allclose(depth, model.estimate(frame.rgb, frame.rgb_intrinsics), rtol=1e-4)


def test_constant_z_depth_becomes_ray_depth(checkpoint: Path) -> None:
    model = load_monocular_depth(str(checkpoint))
    assert isinstance(model, TransformersMonocularDepth)
    head = model.model.head.conv3
    with torch.no_grad():  # the head now prints 10 m of z-depth everywhere: sigmoid(b) * 80 = 10
        head.weight.zero_()
        head.bias.fill_(math.log(10.0 / 70.0))
    k = CameraIntrinsics(64, 48, 40.0, 40.0, 30.0, 25.0)
    depth = model.estimate(np.zeros((48, 64, 3), np.uint8), k)
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)
    expected = 10.0 * np.sqrt(1.0 + ((u - k.cx) / k.fx) ** 2 + ((v - k.cy) / k.fy) ** 2)
    np.testing.assert_allclose(depth, expected, rtol=1e-4)
    assert depth[0, 0] > 1.3 * depth[25, 30]  # the corner ray is longer than the axial one


class OracleModel:
    """Stands in for the network: the true z-depth of one rendered frame at the processor's size."""

    def __init__(self, z_depth: np.ndarray) -> None:
        self.z = torch.from_numpy(z_depth.astype(np.float32))[None, None]

    def __call__(self, pixel_values: Any) -> SimpleNamespace:
        size = tuple(pixel_values.shape[-2:])
        z = torch.nn.functional.interpolate(self.z, size=size, mode="bilinear", align_corners=False)
        return SimpleNamespace(predicted_depth=z[:, 0])


def test_an_oracle_model_gives_back_the_rendered_ray_depth(model: TransformersMonocularDepth) -> None:
    """The plumbing (processor sizes, the resize back, z to ray) against rendered ground truth."""
    boxes = (Box(15.0, 0.0, 3.0, 3.0, 0.0, 8.0),)
    views = render_viewset(Pose(0.0, 0.0, -12.0, 0.0), boxes, size=64)
    for frame in views.frames.values():
        k = frame.depth_intrinsics
        oracle = TransformersMonocularDepth(
            OracleModel(frame.depth_m / z_to_ray_factor(k)), model.processor, "cpu", 80.0
        )
        depth = oracle.estimate(frame.rgb, k)
        hit = frame.depth_m < frame.max_range_m - 1e-3
        rel = np.abs(depth[hit] - frame.depth_m[hit]) / frame.depth_m[hit]
        assert float(np.median(rel)) < 0.01, frame.name
    assert oracle.estimate(frame.rgb, k)[32, 32] == pytest.approx(12.0, rel=0.01)  # the down view


def test_the_random_model_at_12_m_is_found_untrusted(model: TransformersMonocularDepth) -> None:
    views = render_viewset(Pose(0.0, 0.0, -12.0, 0.0), size=64)
    images = {
        name: DepthImage(model.estimate(f.rgb, f.depth_intrinsics), f.depth_intrinsics, f.timestamp_us)
        for name, f in views.frames.items()
    }
    check = ScaleCheck()
    out = check.check(images, "down", 12.0, "rangefinder")
    # Random weights print about max_depth / 2 (40 m) wherever they look: far beyond a 1.5 rescale.
    assert check.last is not None and check.last.factor is None, check.last
    assert check.last.model_height_m is not None and check.last.model_height_m > 18.0
    assert all(not img.trusted and np.isnan(img.depth_m).all() for img in out.values())
    assert "above ground (rangefinder): scale" in out["down"].note


# --- loading errors: one line each ---


def _copy(checkpoint: Path, dest: Path) -> Path:
    dest.mkdir()
    for f in checkpoint.iterdir():
        (dest / f.name).write_bytes(f.read_bytes())
    return dest


def _edit_config(path: Path, **changes: object) -> None:
    config = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps({**config, **changes}))


def _load_error(path: Path | str, device: str = "cpu") -> str:
    with pytest.raises(ConfigError) as info:
        load_monocular_depth(str(path), device)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_loading_errors_are_one_line(checkpoint: Path, tmp_path: Path) -> None:
    assert "no such checkpoint directory" in _load_error(tmp_path / "missing")
    assert "no config.json" in _load_error(tmp_path)

    qwen = _copy(checkpoint, tmp_path / "qwen")
    _edit_config(qwen, model_type="qwen3_vl")
    assert "not a Depth Anything checkpoint (model_type 'qwen3_vl')" in _load_error(qwen)

    relative = _copy(checkpoint, tmp_path / "relative")
    _edit_config(relative, depth_estimation_type="relative")
    assert "relative-depth" in _load_error(relative)

    no_processor = _copy(checkpoint, tmp_path / "no_processor")
    (no_processor / "preprocessor_config.json").unlink()
    assert "no preprocessor_config.json" in _load_error(no_processor)

    corrupt = _copy(checkpoint, tmp_path / "corrupt")
    (corrupt / "model.safetensors").write_bytes(b"not weights")
    assert "cannot load the depth model" in _load_error(corrupt)

    assert "cannot load the depth model on 'no-such-device'" in _load_error(checkpoint, "no-such-device")


def test_missing_torch_names_the_vlm_extra(checkpoint: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "transformers", None)  # import transformers now raises ImportError
    assert "pip install 'aerobelief[vlm]'" in _load_error(checkpoint)
