"""Episode sets in the UAV-ON JSON schema: generation, reading (ours and the real harness files), stats.

A record holds what UAV-ON holds (``map_name``, ``true_name``, ``size`` as
``class(a*b=area squares)``, ``description``, ``pose``, ``start_pose``, ``info.geodesic_distance``,
``info.euclidean_distance``, ``episode_id``) plus our scene reference (``scene``: seed and kind, and
the target's object id). The object id, like UAV-ON's ``object_name``, is for the simulator and the
metrics only: ``Episode.target_spec()`` is all the agent ever gets.
"""

from __future__ import annotations

import gzip
import itertools
import json
import math
import re
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.configbase import ConfigError
from companion.types import Pose, SizeClass, TargetSpec, wrap_deg

SIZE_SHARES: dict[str, float] = {"small": 0.60, "mid": 0.23, "big": 0.18}
"""UAV-ON size-class shares (normalised when drawing)."""
GEODESIC_QUANTILES_M: tuple[tuple[float, float], ...] = (
    (0.0, 8.0),
    (0.086, 20.0),
    (0.5, 58.0),
    (0.9, 92.0),
    (1.0, 130.0),
)
"""Piecewise-linear CDF of UAV-ON's start-target geodesic distance: (cumulative share, metres)."""
YAW_DECIMALS = 6
"""Start yaw is kept to 1e-6 deg so that it survives the quaternion of the file form exactly."""
SPLIT_SEEDS: dict[str, int] = {"dev": 20_260_000, "test": 20_270_000}
EPISODES_PER_SCENE = 25
_SCENES_PER_WORKER = 2
"""``generate_episodes`` uses worker processes only for more scenes than this per worker."""
START_ALTITUDE_AGL_M = (8.0, 14.0)
START_CLEARANCE_M = 1.5
START_TERRAIN_MARGIN_M = 8.0
START_TRIES = 40
"""Start positions drawn per target before the one nearest the wanted distance is taken."""
"""A start keeps this distance inside the rendered terrain (the views from it see ground, not void)."""
SEARCH_HALF_EXTENT_M = 50.0
_SIZE_RE = re.compile(
    r"^\s*(small|mid|big|large|medium)\s*\(\s*([\d.]+)\s*\*\s*([\d.]+)\s*=\s*([\d.]+)\s*squares?\s*\)\s*$",
    re.IGNORECASE,
)
"""UAV-ON writes ``small(2.0*0.5=1.0 squares)``, with stray spaces, integer sides and the singular
``1 square`` in some real records; all of these are accepted."""


class EpisodeError(ConfigError):
    """An episode record that cannot be used; names the episode id and the reason."""


@dataclass(frozen=True, slots=True)
class Episode:
    episode_id: str
    map_name: str
    true_name: str
    size_class: SizeClass
    size_dims_m: tuple[float, float]
    description: str
    target_ned: tuple[float, float, float]
    start_pose: Pose
    geodesic_distance_m: float
    euclidean_distance_m: float
    scene_seed: int | None = None
    scene_kind: str | None = None
    target_object_id: int | None = None

    @property
    def footprint_m2(self) -> float:
        return self.size_dims_m[0] * self.size_dims_m[1]

    @property
    def size_string(self) -> str:
        a, b = self.size_dims_m
        return f"{self.size_class.value}({a:.1f}*{b:.1f}={a * b:.1f} squares)"

    def target_spec(self) -> TargetSpec:
        """What the agent is told: name, size class, description, footprint. Never the position."""
        return TargetSpec(self.true_name, self.size_class, self.description, self.footprint_m2)

    def to_uavon(self) -> dict[str, Any]:
        yaw = math.radians(self.start_pose.yaw_deg)
        p = self.start_pose
        rec: dict[str, Any] = {
            "episode_id": self.episode_id,
            "map_name": self.map_name,
            "true_name": self.true_name,
            "size": self.size_string,
            "description": self.description,
            "pose": [list(self.target_ned)],
            # AirSim Quaternionr order (x, y, z, w), yaw about the down axis.
            "start_pose": {
                "start_position": [p.north_m, p.east_m, p.down_m],
                "start_quaternionr": [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)],
            },
            "info": {
                "geodesic_distance": round(self.geodesic_distance_m, 3),
                "euclidean_distance": round(self.euclidean_distance_m, 4),
            },
        }
        if self.scene_seed is not None:
            rec["scene"] = {
                "seed": self.scene_seed,
                "kind": self.scene_kind,
                "target_object_id": self.target_object_id,
            }
        return rec


def _req(rec: dict[str, Any], key: str, eid: str) -> Any:
    if key not in rec:
        raise EpisodeError(f"episode {eid}: missing field {key!r}")
    return rec[key]


def _number(value: Any, eid: str, field: str) -> float:
    """``value`` as a finite float. Python's JSON reader accepts NaN and Infinity, which would reach
    the metrics and then the records, so they are refused here with the record and field named."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise EpisodeError(f"episode {eid}: {field} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise EpisodeError(f"episode {eid}: {field} is {value!r}; it must be a finite number")
    return number


def _numbers(values: Any, n: int, eid: str, field: str) -> list[float]:
    """Exactly ``n`` finite numbers, or an EpisodeError saying what ``field`` must hold."""
    if not isinstance(values, list | tuple) or len(values) != n:
        raise EpisodeError(f"episode {eid}: {field} must be a list of {n} numbers, got {values!r}")
    return [_number(v, eid, f"{field}[{i}]") for i, v in enumerate(values)]


def _scene_ref(rec: dict[str, Any], eid: str) -> tuple[int | None, str | None, int | None]:
    """Our scene reference (seed, kind, target object id); absent in UAV-ON's own records."""
    scene = rec.get("scene") or {}
    if not isinstance(scene, dict):
        raise EpisodeError(f"episode {eid}: scene must be an object with seed, kind and target_object_id")
    seed, kind, object_id = scene.get("seed"), scene.get("kind"), scene.get("target_object_id")
    for field, value in (("seed", seed), ("target_object_id", object_id)):
        if value is not None and (not isinstance(value, int) or isinstance(value, bool)):
            raise EpisodeError(f"episode {eid}: scene.{field} must be an integer, got {value!r}")
    if kind is not None and not isinstance(kind, str):
        raise EpisodeError(f"episode {eid}: scene.kind must be a string, got {kind!r}")
    return seed, kind, object_id


def parse_size(text: str, eid: str = "?") -> tuple[SizeClass, tuple[float, float]]:
    m = _SIZE_RE.match(text)
    if not m:
        raise EpisodeError(f"episode {eid}: size {text!r} is not of the form 'small(2.0*0.5=1.0 squares)'")
    word = m.group(1).lower()
    cls = {"large": "big", "medium": "mid"}.get(word, word)
    return SizeClass(cls), (_number(m.group(2), eid, "size"), _number(m.group(3), eid, "size"))


def episode_from_uavon(rec: dict[str, Any]) -> Episode:
    """One record as the UAV-ON harness stores it (stray spaces stripped; ``object_name`` dropped)."""
    if not isinstance(rec, dict):
        raise EpisodeError(f"a JSON {type(rec).__name__}, not an object with the UAV-ON episode fields")
    eid = str(rec.get("episode_id", "?")).strip()
    size_class, dims = parse_size(str(_req(rec, "size", eid)), eid)
    poses = _req(rec, "pose", eid)
    if not isinstance(poses, list) or not poses:
        raise EpisodeError(f"episode {eid}: pose must be a list of [north, east, down] target positions")
    target = _numbers(poses[0], 3, eid, "pose[0]")
    start = _req(rec, "start_pose", eid)
    if not isinstance(start, dict):
        raise EpisodeError(f"episode {eid}: start_pose needs start_position [3] and start_quaternionr [4]")
    pos = _numbers(start.get("start_position"), 3, eid, "start_pose.start_position")
    qx, qy, qz, qw = _numbers(start.get("start_quaternionr"), 4, eid, "start_pose.start_quaternionr")
    yaw_deg = math.degrees(math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)))
    info = _req(rec, "info", eid)
    if not isinstance(info, dict) or not {"geodesic_distance", "euclidean_distance"} <= set(info):
        raise EpisodeError(f"episode {eid}: info needs numeric geodesic_distance and euclidean_distance")
    geo = _number(info["geodesic_distance"], eid, "info.geodesic_distance")
    euc = _number(info["euclidean_distance"], eid, "info.euclidean_distance")
    name = str(_req(rec, "true_name", eid)).strip()
    if not name:
        raise EpisodeError(f"episode {eid}: true_name is empty")
    seed, kind, object_id = _scene_ref(rec, eid)
    return Episode(
        episode_id=eid,
        map_name=str(_req(rec, "map_name", eid)).strip(),
        true_name=name,
        size_class=size_class,
        size_dims_m=(dims[0], dims[1]),
        description=str(_req(rec, "description", eid)).strip(),
        target_ned=(target[0], target[1], target[2]),
        start_pose=Pose(pos[0], pos[1], pos[2], round(wrap_deg(yaw_deg), YAW_DECIMALS)),
        geodesic_distance_m=geo,
        euclidean_distance_m=euc,
        scene_seed=seed,
        scene_kind=kind,
        target_object_id=object_id,
    )


@dataclass(frozen=True, slots=True)
class ReadResult:
    episodes: list[Episode]
    rejected: list[str]


_GZIP_MAGIC = b"\x1f\x8b"


def _load_json_file(p: Path) -> Any:
    """The JSON in ``p`` (gzipped when it says so by name or by its first bytes); every way the file
    can be unusable becomes an EpisodeError naming it."""
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise EpisodeError(f"{p}: no such file; give an episode file (JSON, or .json.gz)") from None
    except OSError as err:
        raise EpisodeError(f"{p}: cannot be read ({err.strerror or err}); give an episode file") from None
    if p.suffix == ".gz" or raw.startswith(_GZIP_MAGIC):
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as err:
            raise EpisodeError(
                f"{p}: not a valid, complete gzip file ({err}); copy it again, or give the uncompressed JSON"
            ) from None
    if not raw.strip():
        raise EpisodeError(f"{p}: the file is empty; expected a JSON list of UAV-ON episode records")
    try:
        return json.loads(raw)
    except UnicodeDecodeError:
        raise EpisodeError(f"{p}: not UTF-8 text; expected a JSON list of UAV-ON episode records") from None
    except json.JSONDecodeError as err:
        end = " (the file ends early: truncated?)" if err.pos >= len(raw.rstrip()) else ""
        raise EpisodeError(
            f"{p}: not valid JSON at line {err.lineno} column {err.colno}: {err.msg}{end}; "
            "expected a list of UAV-ON episode records"
        ) from None


def read_episodes(path: str | Path) -> ReadResult:
    """Read a JSON (or .json.gz) list of UAV-ON records; unusable ones are reported, never altered."""
    p = Path(path)
    data = _load_json_file(p)
    if isinstance(data, dict) and "episodes" in data:
        data = data["episodes"]
    if not isinstance(data, list):
        raise EpisodeError(
            f"{p}: expected a list of episode records (or an object with an 'episodes' list), "
            f"got a JSON {type(data).__name__}"
        )
    episodes, rejected = [], []
    for index, rec in enumerate(data):
        try:
            episodes.append(episode_from_uavon(rec))
        except EpisodeError as err:
            rejected.append(str(err) if isinstance(rec, dict) else f"record {index}: {err}")
    return ReadResult(episodes, rejected)


def write_episodes(episodes: Sequence[Episode], path: str | Path) -> None:
    """Write atomically (temp file + rename); gzip when the name ends in .gz."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps([e.to_uavon() for e in episodes], indent=1, allow_nan=False).encode()
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_bytes(gzip.compress(text, mtime=0) if p.suffix == ".gz" else text)
    tmp.replace(p)


def _quantile_to_distance(u: float) -> float:
    pts = GEODESIC_QUANTILES_M
    for (q0, d0), (q1, d1) in itertools.pairwise(pts):
        if u <= q1:
            return d0 + (d1 - d0) * (u - q0) / max(q1 - q0, 1e-9)
    return pts[-1][1]


def _dims_as_written(dims: tuple[float, float]) -> tuple[float, float]:
    """Footprint sides as the size string stores them, so an episode equals its file form."""
    return round(dims[0], 1), round(dims[1], 1)


def _offset_in_box(horiz_m: float, half_m: float, rng: np.random.Generator) -> tuple[float, float]:
    """A horizontal offset of length ``horiz_m`` (capped at the box diagonal) inside a +/-half_m box."""
    horiz_m = min(horiz_m, half_m * math.sqrt(2.0))
    if horiz_m <= half_m:
        theta = float(rng.uniform(-math.pi, math.pi))
    else:
        # Only bearings near a diagonal keep both components inside the box.
        lo, hi = math.acos(half_m / horiz_m), math.asin(half_m / horiz_m)
        theta = float(rng.uniform(min(lo, hi), max(lo, hi))) + float(rng.integers(4)) * math.pi / 2.0
    return horiz_m * math.cos(theta), horiz_m * math.sin(theta)


def _episodes_for_scene(seed: int, kind: str, first_index: int, count: int, prefix: str) -> list[Episode]:
    from sim.world.catalogue import CATEGORIES, describe, footprint_dims_m
    from sim.world.collision import Occupancy, SceneCollider
    from sim.world.generator import generate_scene
    from sim.world.scene import ObjectKind

    scene = generate_scene(seed, kind)
    collider = SceneCollider(scene)
    occupancy = Occupancy(scene)
    rng = np.random.default_rng(np.random.PCG64([seed, 7]))
    by_class: dict[str, list[Any]] = {c: [] for c in SIZE_SHARES}
    for obj in scene.objects:
        if obj.kind is ObjectKind.CATALOGUE and obj.category in CATEGORIES:
            by_class[CATEGORIES[obj.category].size_class.value].append(obj)
    classes = [c for c in SIZE_SHARES if by_class[c]]
    shares = np.array([SIZE_SHARES[c] for c in classes])
    shares /= shares.sum()
    out: list[Episode] = []
    index = first_index
    attempts = 0
    while len(out) < count and attempts < count * 20:
        attempts += 1
        size = classes[int(rng.choice(len(classes), p=shares))]
        obj = by_class[size][int(rng.integers(len(by_class[size])))]
        spec = CATEGORIES[obj.category]
        xs = [p.north_m for p in obj.primitives]
        ys = [p.east_m for p in obj.primitives]
        tn, te = float(np.mean(xs)), float(np.mean(ys))
        top = max(p.base_up_m + p.height_m for p in obj.primitives)
        base = min(p.base_up_m for p in obj.primitives)
        target = (tn, te, -0.5 * (top + base))
        want = _quantile_to_distance(float(rng.uniform()))
        best: tuple[float, Pose, float] | None = None
        # Start draws come from their own stream: how many tries a target takes leaves the next
        # targets and distances unchanged.
        tries = np.random.default_rng(np.random.PCG64([seed, 8, attempts]))
        for _ in range(START_TRIES):
            # Aim the horizontal offset so that the 3-D distance lands near the wanted geodesic.
            alt = float(tries.uniform(*START_ALTITUDE_AGL_M))
            # The wanted distance is geodesic, which runs ~8 % over the straight line in these scenes.
            start_up = float(scene.ground_up_m(tn, te)) + alt
            horiz = math.sqrt(max((want / 1.08) ** 2 - (start_up + target[2]) ** 2, 0.0))
            dn, de = _offset_in_box(horiz, SEARCH_HALF_EXTENT_M - 2.0, tries)
            sn, se = tn - dn, te - de
            if max(abs(sn), abs(se)) > scene.half_extent_m - START_TERRAIN_MARGIN_M:
                continue
            sd = -(float(scene.ground_up_m(sn, se)) + alt)
            if not collider.point_clear(sn, se, sd, START_CLEARANCE_M):
                continue
            geo = occupancy.geodesic_distance_m((sn, se, sd), target)
            if not math.isfinite(geo):
                continue
            pose = Pose(sn, se, sd, round(float(tries.uniform(-180.0, 180.0)), YAW_DECIMALS))
            err = abs(geo - want)
            if best is None or err < abs(best[0] - want):
                best = (geo, pose, err)
            if err < 0.1 * want:
                break
        if best is None:
            continue
        geo, pose, _ = best
        out.append(
            Episode(
                episode_id=f"{prefix}-{index:05d}",
                map_name=f"{kind}_{seed}",
                true_name=spec.name,
                size_class=spec.size_class,
                size_dims_m=_dims_as_written(footprint_dims_m(obj)),
                description=describe(obj),
                target_ned=target,
                start_pose=pose,
                geodesic_distance_m=round(float(geo), 3),
                euclidean_distance_m=round(pose.distance_to(*target), 4),
                scene_seed=seed,
                scene_kind=kind,
                target_object_id=obj.object_id,
            )
        )
        index += 1
    return out


def generate_episodes(
    count: int, split: str | None = None, seed: int | None = None, workers: int = 1
) -> list[Episode]:
    """Deterministic episodes: ``split`` (dev/test) or any ``seed``; 25 per scene, scene kinds in turn.

    Scene ``k`` holds the ids ``25k`` to ``25k + 24``, so one episode can be made from its own scene
    (``episode_at``); a scene that yields fewer leaves a gap in the ids, not a shift. ``workers`` > 1
    generates the scenes in that many processes: the same episodes (a scene is asked for as many as
    the scenes before it leave to make, so from a scene that yields fewer than asked on, the rest are
    made here, in turn)."""
    base, prefix = _sequence(split, seed)
    episodes: list[Episode] = []
    scene_index = 0
    # Starting a process costs about a scene's generation: worth it from a few scenes per worker on.
    if workers > 1 and count > _SCENES_PER_WORKER * workers * EPISODES_PER_SCENE:
        from sim.bench.runner import spawn_pool

        asked = [min(EPISODES_PER_SCENE, count - k) for k in range(0, count, EPISODES_PER_SCENE)]
        with spawn_pool(min(workers, len(asked))) as pool:
            made = pool.map(
                _scene_episodes, itertools.repeat(base), itertools.repeat(prefix), range(len(asked)), asked
            )
            for n, scene in zip(asked, made, strict=True):
                episodes += scene
                scene_index += 1
                if len(scene) < n:
                    break  # the scenes after it were asked for too few
    while len(episodes) < count:
        n = min(EPISODES_PER_SCENE, count - len(episodes))
        episodes += _scene_episodes(base, prefix, scene_index, n)
        scene_index += 1
    return episodes


def episode_at(index: int, split: str | None = None, seed: int | None = None) -> Episode:
    """Episode number ``index`` (its id ``<split>-<index>``), generating only the scene that holds it."""
    base, prefix = _sequence(split, seed)
    if index < 0:
        raise ConfigError(f"episode index {index}: must be 0 or more")
    scene_index, within = divmod(index, EPISODES_PER_SCENE)
    wanted = f"{prefix}-{index:05d}"
    for episode in _scene_episodes(base, prefix, scene_index, within + 1):
        if episode.episode_id == wanted:
            return episode
    raise ConfigError(f"episode {wanted}: its scene yields fewer episodes; choose another index")


def _sequence(split: str | None, seed: int | None) -> tuple[int, str]:
    """The base scene seed and the id prefix of a split or seed."""
    if (split is None) == (seed is None):
        raise ConfigError("give exactly one of a split (dev, test) or a seed")
    if split is not None and split not in SPLIT_SEEDS:
        raise ConfigError(f"unknown split {split!r}; allowed: {', '.join(SPLIT_SEEDS)} (or pass a seed)")
    base = SPLIT_SEEDS[split] if split is not None else int(seed)  # type: ignore[arg-type]
    return base, split if split is not None else f"s{base}"


def _scene_episodes(base: int, prefix: str, scene_index: int, count: int) -> list[Episode]:
    from sim.world.generator import SCENE_KINDS

    kinds = sorted(SCENE_KINDS)
    kind = kinds[scene_index % len(kinds)]
    return _episodes_for_scene(base + scene_index, kind, scene_index * EPISODES_PER_SCENE, count, prefix)


def episode_stats(episodes: Iterable[Episode]) -> dict[str, Any]:
    """The distributions UAV-ON reports, to compare a generated set with the benchmark."""
    eps = list(episodes)
    n = len(eps)
    geo = np.array([e.geodesic_distance_m for e in eps]) if eps else np.zeros(1)
    euc = np.array([e.euclidean_distance_m for e in eps]) if eps else np.zeros(1)
    cats: dict[str, int] = {}
    for e in eps:
        cats[e.true_name] = cats.get(e.true_name, 0) + 1
    return {
        "count": n,
        "size_share": {c: (sum(e.size_class.value == c for e in eps) / n if n else 0.0) for c in SIZE_SHARES},
        "geodesic_m": {"median": float(np.median(geo)), "p90": float(np.percentile(geo, 90))},
        "euclidean_m": {"median": float(np.median(euc))},
        "within_20m_share": float(np.mean(euc <= 20.0)) if n else 0.0,
        "categories": len(cats),
    }
