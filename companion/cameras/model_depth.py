"""The ``model`` depth source: monocular metric depth in process, checked every step against an
independent height above ground.

``load_monocular_depth`` loads a Depth Anything V2 metric checkpoint (the ``-Metric-Outdoor-*-hf``
family) through transformers from a local directory only; torch and transformers are imported there,
so a mission without the model never needs them (the ``vlm`` extra installs them). The model predicts
z-depth-like metres at the processor's input size; ``estimate`` resizes it back to the requested
intrinsics and turns it into the project's ray depth (``companion.types``).

A monocular model's metric error is mostly one global scale, and it is silent when it is wrong.
``ScaleCheck`` measures that scale on the down view (median height of a centre patch, as
``companion.vehicle.agl`` does) against a reference height (a downward rangefinder, else the altitude
above home over flat ground): within bounds every view is rescaled, beyond them every view becomes
untrusted (all NaN), which the execution backbone treats as unknown, never free.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from pydantic import Field

from companion.cameras.depth import DepthImage, MonocularDepth
from companion.configbase import ConfigError, StrictModel
from companion.geometry import centre_patch_below, z_to_ray_factor
from companion.types import CameraIntrinsics

F32 = npt.NDArray[np.float32]
MODEL_TYPE = "depth_anything"
CHECKPOINT_HINT = "use a Depth-Anything-V2-Metric-Outdoor-{Small,Base,Large}-hf checkpoint"


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def _read_config(path: Path) -> dict[str, Any]:
    """The checkpoint's config.json, checked to be a metric Depth Anything model (read as plain JSON
    so that a wrong directory fails before torch is even imported)."""
    config_file = path / "config.json"
    if not config_file.is_file():
        raise ConfigError(f"{path}: no config.json, not a transformers checkpoint; {CHECKPOINT_HINT}")
    try:
        config = json.loads(config_file.read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{config_file}: unreadable ({_one_line(err)})") from err
    model_type = config.get("model_type") if isinstance(config, dict) else None
    if model_type != MODEL_TYPE:
        raise ConfigError(
            f"{path}: not a Depth Anything checkpoint (model_type {model_type!r}); {CHECKPOINT_HINT}"
        )
    if config.get("depth_estimation_type") != "metric":
        # A relative model predicts affine-invariant disparity: no metres to rescale.
        raise ConfigError(
            f"{path}: a relative-depth Depth Anything checkpoint gives no metres; {CHECKPOINT_HINT}"
        )
    if not (path / "preprocessor_config.json").is_file():
        raise ConfigError(f"{path}: no preprocessor_config.json (the image processor); {CHECKPOINT_HINT}")
    return config


class TransformersMonocularDepth:
    """``MonocularDepth`` on a Depth Anything metric checkpoint; made by ``load_monocular_depth``.

    One instance serves every capture thread: inference runs under a lock (one forward pass at a time
    is what the CPU or GPU can do anyway)."""

    def __init__(self, model: Any, processor: Any, device: str, max_depth_m: float) -> None:
        self.model = model
        self.processor = processor
        self.device = device
        self.max_depth_m = max_depth_m
        """The model's output ceiling (80 m for the outdoor checkpoints)."""
        self._lock = threading.Lock()

    def estimate(self, rgb: npt.NDArray[np.uint8], intrinsics: CameraIntrinsics) -> F32:
        """Metric ray depth (m) at ``intrinsics``' size; NaN where the model gives nothing usable.

        ``intrinsics`` are the RGB camera's, scaled to the wanted depth size (``CameraIntrinsics.scaled``)."""
        return self.estimate_many([rgb], [intrinsics])[0]

    def estimate_many(
        self, rgbs: Sequence[npt.NDArray[np.uint8]], intrinsics: Sequence[CameraIntrinsics]
    ) -> list[F32]:
        """``estimate`` for several images; one batched forward pass when they share a size."""
        if len(rgbs) != len(intrinsics):
            raise ValueError(f"{len(rgbs)} images for {len(intrinsics)} intrinsics")
        for rgb, k in zip(rgbs, intrinsics, strict=True):
            if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
                raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
            # Resizing is not reprojection: the intrinsics must describe this image, at any scale.
            if abs(rgb.shape[1] * k.height - rgb.shape[0] * k.width) > 0.02 * rgb.shape[0] * k.width:
                size = f"{rgb.shape[1]}x{rgb.shape[0]}"
                raise ValueError(f"image {size} and intrinsics {k.width}x{k.height} differ in aspect")
        if not rgbs:
            return []
        if len({rgb.shape for rgb in rgbs}) > 1:
            return [self.estimate_many([rgb], [k])[0] for rgb, k in zip(rgbs, intrinsics, strict=True)]
        z_depths = self._infer(rgbs, [(k.height, k.width) for k in intrinsics])
        out = []
        for z, k in zip(z_depths, intrinsics, strict=True):
            ray = z.reshape(k.height, k.width) * z_to_ray_factor(k)
            # Bicubic resizing can undershoot at sharp edges; a non-positive depth is no reading.
            ray[~(ray > 0.0)] = np.nan
            out.append(ray.astype(np.float32, copy=False))
        return out

    def _infer(self, rgbs: Sequence[npt.NDArray[np.uint8]], sizes: list[tuple[int, int]]) -> list[F32]:
        import torch

        with self._lock, torch.inference_mode():
            inputs = self.processor(images=list(rgbs), return_tensors="pt")
            pixels = inputs["pixel_values"].to(self.device)
            outputs = self.model(pixel_values=pixels)
            # The processor's own resize back to each frame (bicubic, transformers >= 4.45).
            post = self.processor.post_process_depth_estimation(outputs, target_sizes=sizes)
            return [p["predicted_depth"].float().cpu().numpy() for p in post]


def load_monocular_depth(checkpoint_dir: str, device: str = "cpu") -> MonocularDepth:
    """A Depth Anything V2 metric model from a local checkpoint (never downloaded), on ``device``.

    Raises ``ConfigError`` (one line) when the directory is missing or holds no metric Depth Anything
    checkpoint, when torch or transformers are not installed, or when the weights do not load."""
    path = Path(checkpoint_dir).expanduser()
    if not path.is_dir():
        raise ConfigError(f"{path}: no such checkpoint directory (models are never downloaded)")
    config = _read_config(path)
    try:
        import torch
        from transformers import AutoImageProcessor, DepthAnythingForDepthEstimation
    except ImportError as err:
        raise ConfigError(
            f"the model depth source needs torch and transformers ({_one_line(err)}); "
            "install them with pip install 'aerobelief[vlm]'"
        ) from err
    try:
        torch_device = torch.device(device)
        # Any: transformers' decorated and overloaded methods defeat mypy's view of these objects.
        model = cast(Any, DepthAnythingForDepthEstimation.from_pretrained(path, local_files_only=True))
        model.to(torch_device).eval()
        processor = AutoImageProcessor.from_pretrained(path, local_files_only=True)
    except Exception as err:  # corrupt weights, a wrong device: one line for the operator
        raise ConfigError(f"{path}: cannot load the depth model on {device!r} ({_one_line(err)})") from err
    if not hasattr(processor, "post_process_depth_estimation"):
        raise ConfigError(f"{path}: its image processor {type(processor).__name__} is not a depth processor")
    return TransformersMonocularDepth(model, processor, str(torch_device), float(config.get("max_depth", 0)))


class ScaleCheckConfig(StrictModel):
    """How the model's scale is checked against the height above ground every step."""

    max_rescale: float = Field(1.5, gt=1.0)
    """The largest scale correction accepted, either way: a factor (reference / model) in
    [1 / max_rescale, max_rescale] rescales every view; beyond it the model is lost (wrong scene type,
    sky, a covered lens) and every view becomes untrusted."""
    patch_fraction: float = Field(0.2, gt=0.0, le=1.0)
    """Side of the down view's centre patch as a fraction of the image side."""
    min_valid_fraction: float = Field(0.5, gt=0.0, le=1.0)
    """At least this share of the patch must have finite positive depth pointing down."""
    max_off_vertical_deg: float = Field(45.0, gt=0.0, lt=90.0)
    """Patch pixels whose ray is farther than this from straight down are not used (they see the
    horizon or facades, not the ground under the vehicle)."""
    min_reference_m: float = Field(1.0, ge=0.0)
    """A reference height below this (on the ground, a rangefinder under its minimum range) checks
    nothing: depth is untrusted until the vehicle is higher."""


@dataclasses.dataclass(frozen=True, slots=True)
class ScaleVerdict:
    """The outcome of one check: the factor applied (None: untrusted) and the note for the events."""

    factor: float | None
    note: str
    model_height_m: float | None = None


def choose_reference_agl_m(
    rangefinder_m: float | None, altitude_above_home_m: float | None
) -> tuple[float | None, str]:
    """The reference height and its source: a downward rangefinder reading (DISTANCE_SENSOR, already
    checked against its min/max range and corrected for tilt by the caller), else the altitude above
    home, which is the height above ground only over flat ground at home's level."""
    if rangefinder_m is not None and math.isfinite(rangefinder_m) and rangefinder_m > 0.0:
        return float(rangefinder_m), "rangefinder"
    if altitude_above_home_m is not None and math.isfinite(altitude_above_home_m):
        return float(altitude_above_home_m), "altitude above home"
    return None, "none"


class ScaleCheck:
    """Checks the model's scale on the down view and rescales or distrusts every view.

    Per step, the rig calls ``check(images, "down", reference_agl_m, source)`` with all views' model
    depth (each at its own intrinsics) and the reference height from ``choose_reference_agl_m``, and
    uses the returned images. The down view's height is the median over the centre patch of ray depth
    times the ray's downward component; the camera is gimbal-stabilised, so that component follows
    from its pitch below the horizon alone (``down_pitch_deg``, 90 for a nadir camera;
    ``CameraMount.pitch_down_deg``). ``last`` keeps the latest verdict.
    """

    def __init__(self, config: ScaleCheckConfig | None = None) -> None:
        self.config = config or ScaleCheckConfig()
        self.last: ScaleVerdict | None = None

    def model_height_m(self, down: DepthImage, down_pitch_deg: float = 90.0) -> float | None:
        """The down view's median centre-patch height below the camera; None with too few readings."""
        cfg = self.config
        depth = down.depth_m
        if depth.size == 0:
            return None
        # World down in the optical frame (x right, y down, z forward) of a level camera pitched down.
        p = math.radians(down_pitch_deg)
        down_optical = np.array([0.0, math.cos(p), math.sin(p)])
        patch, down_component = centre_patch_below(depth, down.intrinsics, down_optical, cfg.patch_fraction)
        ok = (
            np.isfinite(patch)
            & (patch > 0.0)
            & (down_component >= math.cos(math.radians(cfg.max_off_vertical_deg)))
        )
        if ok.mean() < cfg.min_valid_fraction:
            return None
        return float(np.median(patch[ok] * down_component[ok]))

    def assess(
        self,
        down: DepthImage | None,
        reference_agl_m: float | None,
        source: str = "",
        down_pitch_deg: float = 90.0,
    ) -> ScaleVerdict:
        """The factor to apply (reference / model height) or why the depth is untrusted."""
        cfg = self.config
        ref = f" ({source})" if source else ""
        if reference_agl_m is None or not math.isfinite(reference_agl_m):
            return ScaleVerdict(None, "no reference height above ground; depth untrusted")
        if reference_agl_m < cfg.min_reference_m:
            return ScaleVerdict(
                None,
                f"reference {reference_agl_m:.1f} m above ground{ref} below {cfg.min_reference_m:.1f} m; "
                "depth untrusted",
            )
        if down is None:
            return ScaleVerdict(None, "no down view to check the model's scale; depth untrusted")
        model_m = self.model_height_m(down, down_pitch_deg) if down.trusted else None
        if model_m is None or model_m <= 0.0:
            return ScaleVerdict(
                None, "too little model depth under the vehicle to check its scale; depth untrusted"
            )
        factor = reference_agl_m / model_m
        if not 1.0 / cfg.max_rescale <= factor <= cfg.max_rescale:
            return ScaleVerdict(
                None,
                f"model depth {model_m:.1f} m vs {reference_agl_m:.1f} m above ground{ref}: scale "
                f"{factor:.2f} beyond {cfg.max_rescale:g}; depth untrusted",
                model_m,
            )
        return ScaleVerdict(
            factor,
            f"model depth {model_m:.1f} m vs {reference_agl_m:.1f} m above ground{ref}: rescaled by "
            f"{factor:.2f}",
            model_m,
        )

    def check(
        self,
        images: Mapping[str, DepthImage],
        down_view: str,
        reference_agl_m: float | None,
        source: str = "",
        down_pitch_deg: float = 90.0,
    ) -> dict[str, DepthImage]:
        """Every view rescaled by the down view's factor, or every view untrusted (all NaN), each with
        the verdict's note. A view that was already untrusted stays so."""
        verdict = self.assess(images.get(down_view), reference_agl_m, source, down_pitch_deg)
        self.last = verdict
        out: dict[str, DepthImage] = {}
        for name, image in images.items():
            if verdict.factor is None or not image.trusted:
                out[name] = untrusted(image, verdict.note if image.trusted else image.note)
            else:
                scaled = (image.depth_m * np.float32(verdict.factor)).astype(np.float32, copy=False)
                out[name] = dataclasses.replace(image, depth_m=scaled, note=verdict.note)
        return out


def untrusted(image: DepthImage, note: str) -> DepthImage:
    """``image`` with every pixel NaN and ``trusted`` False (NaN is unknown, never free space)."""
    nan = np.full(image.depth_m.shape, np.nan, dtype=np.float32)
    return dataclasses.replace(image, depth_m=nan, trusted=False, note=note)
