"""`aerobelief world preview`: the four views at an episode's start pose and a top-down map, each
titled with what it shows (figures from ``sim.figures``)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from companion.config import ConfigError
from sim.figures import (
    BOX_BGR,
    START_BGR,
    TARGET_BGR,
    Figure,
    LegendEntry,
    colour_bar,
    draw_target,
    legend_strip,
    titled,
    vstack,
)
from sim.world.scene import PrimitiveKind, Scene

MAP_PX_PER_M = 3.0
SEARCH_HALF_M = 50.0
"""Half side of the UAV-ON search box around the start (``method.search_half_extent_m``'s default)."""


def _ids_to_color(ids: np.ndarray) -> np.ndarray:
    """A stable false colour per instance id (sky black)."""
    h = (ids.astype(np.uint64) * np.uint64(2654435761)) & np.uint64(0xFFFFFF)
    img = np.stack(
        [(h >> np.uint64(16)) & np.uint64(255), (h >> np.uint64(8)) & np.uint64(255), h & np.uint64(255)], -1
    )
    img = img.astype(np.uint8)
    img[ids == 0] = 0
    return img


def top_down_map(
    scene: Scene,
    start_ne: tuple[float, float] | None = None,
    target_ne: tuple[float, float] | None = None,
    box_half_m: float = SEARCH_HALF_M,
) -> np.ndarray:
    """Terrain colours with object footprints, north up, in BGR for OpenCV; with the start, the
    search box of ``box_half_m`` around it and the target where given."""
    t = scene.terrain
    colors = np.ascontiguousarray(t.colors_rgb[::-1, :, ::-1])  # rows north -> image up; RGB -> BGR
    scale = MAP_PX_PER_M * t.cell_m
    img = cv2.resize(colors, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    h = img.shape[0]

    def px(north_m: float, east_m: float) -> tuple[int, int]:
        x = (east_m - t.origin_east_m) * MAP_PX_PER_M
        y = h - (north_m - t.origin_north_m) * MAP_PX_PER_M
        return round(x), round(y)

    for obj in scene.objects:
        for p in sorted(obj.primitives, key=lambda q: q.base_up_m + q.height_m):
            bgr = tuple(int(c) for c in p.color_rgb[::-1])
            if p.kind is PrimitiveKind.BOX:
                yaw = math.radians(p.yaw_deg)
                c, s = math.cos(yaw), math.sin(yaw)
                corners = []
                for dx, dy in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
                    ln, le = dx * p.size_x_m / 2.0, dy * p.size_y_m / 2.0
                    corners.append(px(p.north_m + ln * c - le * s, p.east_m + ln * s + le * c))
                cv2.fillConvexPoly(img, np.array(corners, np.int32), bgr)
            else:
                radius = max(1, round(p.size_x_m / 2.0 * MAP_PX_PER_M))
                cv2.circle(img, px(p.north_m, p.east_m), radius, bgr, -1)
    if start_ne is not None:
        cv2.circle(img, px(*start_ne), 6, START_BGR, 2)
        n0, e0 = start_ne
        half = box_half_m
        cv2.rectangle(img, px(n0 + half, e0 - half), px(n0 - half, e0 + half), BOX_BGR, 1)
    if target_ne is not None:
        draw_target(img, px(*target_ne), 18)
    return img


def check_scene_choice(seed: int, kind: str | None) -> None:
    """ConfigError for a seed or kind no scene can be generated from, naming the flag and the fix."""
    from sim.world.generator import SCENE_KINDS

    if seed < 0:
        raise ConfigError(
            f"world preview --seed {seed}: a scene seed is a non-negative integer (0, 1, 2, ...)"
        )
    if kind is not None and kind not in SCENE_KINDS:
        raise ConfigError(
            f"world preview --kind {kind}: unknown scene kind; known kinds: {', '.join(sorted(SCENE_KINDS))}"
        )


def write_preview(seed: int, out_dir: Path, kind: str | None = None) -> dict[Path, str]:
    """Generate the first episode of scene ``seed`` and write its four views and the top-down map,
    each image titled; returns every file written and what it shows."""
    from sim.bench.episodes import _episodes_for_scene
    from sim.render import make_renderer
    from sim.world.generator import SCENE_KINDS, generate_scene

    check_scene_choice(seed, kind)
    kind = kind or sorted(SCENE_KINDS)[seed % len(SCENE_KINDS)]
    scene = generate_scene(seed, kind)
    episodes = _episodes_for_scene(seed, kind, 0, 1, f"preview{seed}")
    if not episodes:
        raise ConfigError(
            f"world preview --seed {seed} --kind {kind}: no feasible episode could be placed; "
            "try another --seed"
        )
    ep = episodes[0]
    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[Path, str] = {}

    def write(name: str, fig: Figure, title: str) -> None:
        written[titled(fig, title).save(out_dir / name)] = title

    scene_name = f"scene {seed} ({kind})"
    with make_renderer(scene) as renderer:
        views = renderer.render(ep.start_pose)
    for name, frame in views.frames.items():
        title = f"{scene_name} {name}"
        write(f"{name}_rgb.png", Figure(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)), f"{title} RGB")
        far = frame.max_range_m
        d = np.clip(frame.depth_m / far, 0.0, 1.0)
        depth = Figure(cv2.applyColorMap((255 * (1.0 - d)).astype(np.uint8), cv2.COLORMAP_VIRIDIS))
        ticks = ((0.0, f"{far:g} m"), (0.5, f"{far / 2:g} m"), (1.0, "0 m"))  # near is bright
        bar = colour_bar("depth", depth.width, cv2.COLORMAP_VIRIDIS, ticks)
        write(f"{name}_depth.png", vstack([depth, bar]), f"{title} depth")
        assert frame.instance_id is not None
        write(f"{name}_ids.png", Figure(_ids_to_color(frame.instance_id)), f"{title} instance ids")
    s = ep.start_pose
    top = Figure(top_down_map(scene, (s.north_m, s.east_m), ep.target_ned[:2]))
    legend = legend_strip(
        [
            LegendEntry("start", "circle", START_BGR),
            LegendEntry(f"search box +/-{SEARCH_HALF_M:g} m", "box", BOX_BGR),
            LegendEntry(f"target: {ep.true_name}", "star", TARGET_BGR),
        ],
        top.width,
    )
    write("top_down.png", vstack([top, legend]), f"{scene_name} from above, north up, {MAP_PX_PER_M:g} px/m")
    info = out_dir / "episode.txt"
    info.write_text(
        f"scene {seed} ({kind}); target {ep.true_name} ({ep.size_string}): {ep.description}\n"
        f"start {s}\ngeodesic {ep.geodesic_distance_m:.1f} m, euclidean {ep.euclidean_distance_m:.1f} m\n"
    )
    written[info] = f"{scene_name}: the episode's target, start and distances"
    return written
