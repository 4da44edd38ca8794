"""Sensor realism for the benchmark (``aerobelief bench --realism``): what the agent perceives is
degraded like a real sensor suite's, while the simulator stays true.

Presets (``PRESETS``; ``exact`` is the default and changes nothing: the bench builds none of the
wrappers below, so its records are byte-identical to a run without the option):

* ``exact``: rendered ray depth, true height above ground and true pose, as before.
* ``stereo``: a 10 cm baseline stereo depth camera plus a VIO-style pose estimate and a downward
  rangefinder (``STEREO``, numbers and their reasoning in its fields' notes).
* ``monocular``: metric depth from a monocular model: about 10 % relative error, with a scale error
  shared by the whole episode, and the same pose and height errors as ``stereo``.

Who sees what:

* The vehicle (``DriftingVehicle`` around ``KinematicVehicle``) flies and checks collisions at the
  TRUE pose. ``state()`` reports the ESTIMATED pose and a noisy height above ground. The estimate moves
  exactly as commanded (the controller converges on its own estimate); the true vehicle moves by the
  commanded body-frame displacement plus the odometry error (a random walk in position, height and
  yaw). So the drift is an error of where the vehicle believes it is, and also makes the true motion
  miss the commanded one relative to the obstacles the shield checked: the safety margins must absorb
  it. ``ActionResult.achieved`` is the TRUE pose (the supervisor puts it in the record's trajectory,
  which the metrics score); ``commanded`` is in the estimate's frame. The agent reads neither.
* The cameras (``RealismRig``) render at the TRUE pose (the camera really is there); the agent's
  frames carry ``tf_camera_to_world`` of the ESTIMATED pose (what the agent believes), degraded depth
  and the sensor's range limit as ``max_range_m``. The metric-side rig it wraps (coverage) sees the
  true frames.
* The simulated observer (the stand-in VLM; it reads depth, ids and the camera position to decide
  what a model would see in the RGB) is handed the TRUE frame of each view the agent got a degraded
  copy of (``TrueFrameObserver``): the RGB a model reads is the same either way.

Depth beyond the range limit, and sky, read as far (``max_range_m`` = the limit), not unknown: a
stereo matcher's disparity search stops at the disparity of the limit, so "no match closer than the
limit" is what it measures there; and the shield treats an unknown (NaN) pixel as a return anywhere
along its ray, so a NaN sky would block every motion towards it (every forward motion, as the front
view always holds sky). Far beyond the limit cannot hide an obstacle from the shield: it checks only
the step plus its clearance (about 7.5 m), far inside the limit. Invalid pixels (no stereo match: a
random share and the occlusion edges of depth jumps) are filled by the pipeline's conservative hole
filling (the nearest valid depth within ``hole_fill_px``, as a RealSense "nearest from around" filter
does), and what it cannot fill stays NaN: the blobs (``blob_rate``), textureless patches too large to
fill, which the shield must then treat as unknown.

All randomness comes from numpy Generators seeded from the episode's seed and ``SALT``: records stay
deterministic per episode, whichever executor runs them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from companion.config import ConfigError
from companion.geometry import unit_rays
from companion.types import (
    Action,
    CameraFrame,
    CameraIntrinsics,
    Pose,
    TargetCue,
    TargetSpec,
    ViewObservation,
    ViewSet,
    commanded_pose,
    wrap_deg,
)
from companion.vehicle.base import ActionResult, VehicleState

SALT = 0x5E45
"""Mixed into the episode seed: the realism draws are their own stream, apart from the observer's."""


@dataclass(frozen=True, slots=True)
class SensorRealism:
    """How the agent's sensors err. Every default is exact (no error)."""

    name: str = "exact"
    # ---- depth ------------------------------------------------------------------------------------
    disparity_sigma_px: float = 0.0
    """Stereo matching noise in disparity, at the sensor's native resolution (``focal_px``). The
    depth (z) error then grows with the square of the range: sigma_z = z^2 sigma_d / (f B)."""
    baseline_m: float = 0.10
    """Stereo baseline B."""
    focal_px: float = 640.0
    """Native focal length f of the depth sensor in pixels (the disparity is measured there, not at
    the bench's downsampled depth image): 1280 px across a 90 degree field of view."""
    relative_sigma: float = 0.0
    """Per-pixel relative depth error (a monocular model's), independent per pixel."""
    scale_sigma: float = 0.0
    """Relative error of a depth scale shared by every pixel of every frame of the episode (a
    monocular model's metric scale), drawn once per episode."""
    range_limit_m: float | None = None
    """Farthest depth the sensor reports; beyond it (and sky) reads far, as ``max_range_m``. None:
    the rendered range."""
    hole_fraction: float = 0.0
    """Share of pixels without a stereo match, at random."""
    edge_jump: float = 0.0
    """Pixels next to a depth jump of more than this share of their depth lose their match too (the
    occluded strip beside an edge, where one camera sees what the other cannot). 0: none."""
    hole_fill_px: int = 0
    """Holes are filled with the nearest (smallest) valid depth within this many pixels; those with
    none stay NaN. 0: no filling, every hole is NaN."""
    blob_rate: float = 0.0
    """Chance per frame of one textureless patch too large to fill: a disk of NaN."""
    blob_radius_px: tuple[int, int] = (4, 12)
    """Radius range of such a patch, in depth-image pixels."""
    # ---- height above ground ----------------------------------------------------------------------
    agl_sigma_m: float = 0.0
    """Noise of the height above ground each ``state()`` reports ..."""
    agl_sigma_fraction: float = 0.0
    """... plus this share of the height (the sigma is ``agl_sigma_m + fraction * height``)."""
    # ---- pose estimate ----------------------------------------------------------------------------
    drift_m_per_m: float = 0.0
    """Horizontal odometry error per metre travelled (sigma per axis, per action)."""
    drift_m_per_action: float = 0.0
    """Horizontal odometry error of every action, hovering turns included (sigma per axis)."""
    drift_down_m_per_action: float = 0.0
    """Vertical estimate error per action (barometric / VIO height drift)."""
    drift_yaw_deg_per_action: float = 0.0
    """Heading estimate error per action."""

    @property
    def is_exact(self) -> bool:
        return dataclasses.replace(self, name="exact") == EXACT


EXACT = SensorRealism()

STEREO = SensorRealism(
    name="stereo",
    # sigma_z = z^2 * 0.1 / (640 * 0.10) = z^2 / 640: 4 cm at 5 m (the shield's reach: negligible
    # against its 2 m clearance), 1.4 m (4.7 %) at 30 m, 2.5 m (6.3 %) at the 40 m limit. 0.1 px is
    # a good matcher's subpixel noise (RealSense D4xx: 0.08 px RMS); a 1280 px wide sensor at 90 deg.
    disparity_sigma_px=0.1,
    baseline_m=0.10,
    focal_px=640.0,
    # Past 40 m the error exceeds 6 % and a disparity under 1.6 px, which matchers leave unmatched.
    range_limit_m=40.0,
    # 3 % of pixels unmatched at random, plus the occlusion strip of every jump of more than 10 %;
    # a 2 px conservative fill leaves only the patches; 5 % of frames hold a patch of 4-12 px radius
    # (an unfillable textureless or saturated area), which stays NaN.
    hole_fraction=0.03,
    edge_jump=0.10,
    hole_fill_px=2,
    blob_rate=0.05,
    blob_radius_px=(4, 12),
    # A downward rangefinder over vegetation and rough ground: 0.3 m plus 2 % (0.7 m at 20 m).
    agl_sigma_m=0.3,
    agl_sigma_fraction=0.02,
    # VIO-grade odometry: 5 cm per metre per axis plus 2 cm per action (0.27 m per 5 m step), a
    # 0.2 deg per action heading walk (2 deg after 100 actions) and 5 cm per action of height: after
    # 100 forward steps of 5 m about 4 m off (2.7 m per axis from the steps, 1.2 m from the heading),
    # 0.8 % of the 500 m flown, inside VIO's typical 0.5-2 %.
    drift_m_per_m=0.05,
    drift_m_per_action=0.02,
    drift_down_m_per_action=0.05,
    drift_yaw_deg_per_action=0.2,
)

MONOCULAR = dataclasses.replace(
    STEREO,
    name="monocular",
    disparity_sigma_px=0.0,
    # Metric monocular models (Depth Anything metric, ZoeDepth, Metric3D) are off by about 10 %
    # (AbsRel 0.05-0.15 outdoors): 5 % per pixel and 8 % of scale shared by the episode.
    relative_sigma=0.05,
    scale_sigma=0.08,
    # A model gives depth everywhere (no matching holes) but is meaningless far out: 60 m.
    range_limit_m=60.0,
    hole_fraction=0.0,
    edge_jump=0.0,
    hole_fill_px=0,
    blob_rate=0.0,
)

PRESETS: dict[str, SensorRealism] = {r.name: r for r in (EXACT, STEREO, MONOCULAR)}


def preset(name: str | SensorRealism) -> SensorRealism:
    """The preset called ``name`` (a ``SensorRealism`` passes through); ConfigError otherwise."""
    if isinstance(name, SensorRealism):
        return name
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown sensor realism {name!r}; known: {', '.join(PRESETS)}") from None


def realism_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The (depth, vehicle) Generators of an episode: separate streams, so the order in which the
    cameras and the vehicle draw does not matter."""
    depth, vehicle = np.random.SeedSequence([seed, SALT]).spawn(2)
    return np.random.default_rng(depth), np.random.default_rng(vehicle)


# --------------------------------------------------------------------------------------------------
# Depth
# --------------------------------------------------------------------------------------------------


def degrade_depth(
    depth_m: npt.NDArray[np.float32],
    intrinsics: CameraIntrinsics,
    max_range_m: float,
    realism: SensorRealism,
    rng: np.random.Generator,
    scale: float = 1.0,
) -> tuple[npt.NDArray[np.float32], float]:
    """``depth_m`` (true ray depth, far at ``max_range_m``) as the sensor reports it, with the range
    it reports far at (``min(range_limit_m, max_range_m)``)."""
    r = realism
    limit = max_range_m if r.range_limit_m is None else min(r.range_limit_m, max_range_m)
    depth = depth_m.astype(np.float64)
    known = ~np.isnan(depth)
    hit = known & (depth < max_range_m)
    out = depth.copy()
    if r.disparity_sigma_px > 0.0:
        rz = unit_rays(intrinsics)[..., 2]
        fb = r.focal_px * r.baseline_m
        with np.errstate(divide="ignore", invalid="ignore"):
            disparity = fb / (depth * rz)
            noisy = disparity + r.disparity_sigma_px * rng.standard_normal(depth.shape)
            # A disparity at or under the limit's is beyond the search range: far.
            out = np.where(noisy > fb / limit, fb / noisy / rz, np.inf)
    if r.relative_sigma > 0.0:
        out = out * (1.0 + r.relative_sigma * rng.standard_normal(depth.shape))
    out = out * scale
    out = np.where(hit & (out > 0.0), np.minimum(out, limit), limit)
    holes = np.zeros(depth.shape, dtype=bool)
    if r.hole_fraction > 0.0:
        holes |= rng.random(depth.shape) < r.hole_fraction
    if r.edge_jump > 0.0:
        d = np.where(hit, depth, max_range_m)
        with np.errstate(invalid="ignore"):
            jump_r = np.abs(np.diff(d, axis=1)) > r.edge_jump * np.minimum(d[:, 1:], d[:, :-1])
            jump_d = np.abs(np.diff(d, axis=0)) > r.edge_jump * np.minimum(d[1:], d[:-1])
        holes[:, 1:] |= jump_r
        holes[:, :-1] |= jump_r
        holes[1:] |= jump_d
        holes[:-1] |= jump_d
    out[holes | ~known] = np.nan
    if r.hole_fill_px > 0 and np.isnan(out).any():
        size = 2 * r.hole_fill_px + 1
        nearest = cv2.erode(
            np.nan_to_num(out, nan=np.inf).astype(np.float32), np.ones((size, size), np.uint8)
        )
        fill = np.isnan(out) & known & np.isfinite(nearest)
        out[fill] = nearest[fill]
    if r.blob_rate > 0.0 and rng.random() < r.blob_rate:
        h, w = depth.shape
        lo, hi = r.blob_radius_px
        radius = int(rng.integers(lo, hi + 1))
        cy, cx = int(rng.integers(0, h)), int(rng.integers(0, w))
        yy, xx = np.ogrid[:h, :w]
        out[(yy - cy) ** 2 + (xx - cx) ** 2 <= radius * radius] = np.nan
    return out.astype(np.float32), float(limit)


# --------------------------------------------------------------------------------------------------
# Vehicle
# --------------------------------------------------------------------------------------------------


def _tf_of(pose: Pose) -> npt.NDArray[np.float64]:
    """4x4 body-level (yaw only) to world transform of ``pose``."""
    yaw = math.radians(pose.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    tf = np.eye(4)
    tf[:2, :2] = [[c, -s], [s, c]]
    tf[:3, 3] = (pose.north_m, pose.east_m, pose.down_m)
    return tf


def believed_from_true(estimate: Pose, true: Pose) -> npt.NDArray[np.float64]:
    """The 4x4 map of true world coordinates to the estimate's: what is at a body offset from the
    true pose is believed at the same body offset from the estimate."""
    return _tf_of(estimate) @ np.linalg.inv(_tf_of(true))


class DriftingVehicle:
    """A ``KinematicVehicle`` (``inner``: the truth) that reports an estimated pose and a noisy height
    above ground (see the module notes)."""

    def __init__(self, inner: Any, realism: SensorRealism, rng: np.random.Generator) -> None:
        self.inner = inner
        self.realism = realism
        self.rng = rng
        self.steps = inner.steps
        self._estimate: Pose = inner.pose
        self._agl: tuple[int, float] | None = None
        self.max_drift_m = 0.0

    @property
    def clock_us(self) -> int:
        return int(self.inner.clock_us)

    @property
    def true_pose(self) -> Pose:
        return self.inner.pose

    @property
    def estimate(self) -> Pose:
        return self._estimate

    def drift_m(self) -> float:
        """Horizontal distance between the estimate and the truth now."""
        t = self.true_pose
        return self._estimate.horizontal_distance_to(t.north_m, t.east_m)

    async def state(self) -> VehicleState:
        true = await self.inner.state()
        # One reading per simulated instant: asking twice between actions gives the same height.
        if self._agl is None or self._agl[0] != true.timestamp_us:
            r = self.realism
            sigma = r.agl_sigma_m + r.agl_sigma_fraction * abs(true.altitude_agl_m)
            self._agl = (true.timestamp_us, true.altitude_agl_m + sigma * float(self.rng.standard_normal()))
        return VehicleState(self._estimate, true.timestamp_us, self._agl[1], collided=true.collided)

    async def execute(self, action: Action) -> ActionResult:
        r = self.realism
        start_true, start_est = self.true_pose, self._estimate
        commanded = commanded_pose(start_est, action, self.steps)
        ideal = commanded_pose(start_true, action, self.steps)
        length = math.dist(
            (ideal.north_m, ideal.east_m, ideal.down_m),
            (start_true.north_m, start_true.east_m, start_true.down_m),
        )
        sigma = r.drift_m_per_m * length + r.drift_m_per_action
        dn, de = sigma * self.rng.standard_normal(2)
        dd = r.drift_down_m_per_action * float(self.rng.standard_normal())
        dyaw = r.drift_yaw_deg_per_action * float(self.rng.standard_normal())
        target = Pose(
            ideal.north_m + float(dn),
            ideal.east_m + float(de),
            ideal.down_m + dd,
            wrap_deg(ideal.yaw_deg + dyaw),
        )
        result: ActionResult = self.inner.move_to(action, target)
        if result.collided:
            # The estimate follows the motion up to where it stopped (the episode ends there).
            tf = believed_from_true(start_est, start_true)
            a = result.achieved
            n, e, d = (tf @ np.array([a.north_m, a.east_m, a.down_m, 1.0]))[:3]
            self._estimate = Pose(
                float(n), float(e), float(d), wrap_deg(a.yaw_deg + start_est.yaw_deg - start_true.yaw_deg)
            )
        else:
            self._estimate = commanded
        self.max_drift_m = max(self.max_drift_m, self.drift_m())
        return dataclasses.replace(result, commanded=commanded)

    async def hold(self) -> None:
        await self.inner.hold()

    async def land(self) -> None:
        await self.inner.land()

    def summary(self) -> dict[str, float]:
        """The estimate's errors, for the record."""
        t, e = self.true_pose, self._estimate
        return {
            "final_drift_m": round(self.drift_m(), 4),
            "max_drift_m": round(self.max_drift_m, 4),
            "final_down_error_m": round(e.down_m - t.down_m, 4),
            "final_yaw_error_deg": round(wrap_deg(e.yaw_deg - t.yaw_deg), 4),
        }


# --------------------------------------------------------------------------------------------------
# Cameras and observer
# --------------------------------------------------------------------------------------------------


class RealismRig:
    """Camera rig that renders at the vehicle's TRUE pose through ``inner`` (which sees the true
    frames) and hands the agent degraded frames placed at the pose it believes (``capture``'s)."""

    def __init__(
        self, inner: Any, vehicle: DriftingVehicle, realism: SensorRealism, rng: np.random.Generator
    ) -> None:
        self.inner = inner
        self.vehicle = vehicle
        self.realism = realism
        self.rng = rng
        self.scale = 1.0 + realism.scale_sigma * float(rng.standard_normal()) if realism.scale_sigma else 1.0
        self._last: list[tuple[CameraFrame, CameraFrame]] = []
        self._last_views: tuple[ViewSet, ViewSet] | None = None
        self.nan_pixels = 0
        self.pixels = 0

    async def capture(self, pose: Pose) -> ViewSet:
        true_views: ViewSet = await self.inner.capture(self.vehicle.true_pose)
        believed = believed_from_true(pose, true_views.pose)
        frames: dict[str, CameraFrame] = {}
        for name, f in true_views.frames.items():
            depth, max_range_m = degrade_depth(
                f.depth_m, f.depth_intrinsics, f.max_range_m, self.realism, self.rng, self.scale
            )
            self.nan_pixels += int(np.isnan(depth).sum())
            self.pixels += depth.size
            frames[name] = dataclasses.replace(
                f, depth_m=depth, tf_camera_to_world=believed @ f.tf_camera_to_world, max_range_m=max_range_m
            )
        views = ViewSet(pose, frames, true_views.timestamp_us)
        self._last = [(frames[n], true_views.frames[n]) for n in frames]
        self._last_views = (views, true_views)
        return views

    def true_frame(self, frame: CameraFrame) -> CameraFrame:
        """The true frame of a degraded one of the last capture (any other frame as it is)."""
        return next((t for f, t in self._last if f is frame), frame)

    def true_views(self, views: ViewSet) -> ViewSet:
        last = self._last_views
        return last[1] if last is not None and last[0] is views else views

    def summary(self) -> dict[str, float]:
        return {"nan_pixel_share": round(self.nan_pixels / max(self.pixels, 1), 5)}


class TrueFrameObserver:
    """The simulated observer given the true frame of each view the agent got a degraded copy of."""

    def __init__(self, inner: Any, rig: RealismRig) -> None:
        self.inner = inner
        self.rig = rig

    async def target_cue(self, target: TargetSpec, views: ViewSet) -> TargetCue:
        return await self.inner.target_cue(target, self.rig.true_views(views))

    async def observe(self, frame: CameraFrame, target: TargetSpec, cue: TargetCue | None) -> ViewObservation:
        return await self.inner.observe(self.rig.true_frame(frame), target, cue)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)
