"""`aerobelief world preview`: the four views at an episode's start pose and a top-down map."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from sim.world.scene import PrimitiveKind, Scene

MAP_PX_PER_M = 3.0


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
    scene: Scene, start_ne: tuple[float, float] | None = None, target_ne: tuple[float, float] | None = None
) -> np.ndarray:
    """Terrain colours with object footprints, north up, in BGR for OpenCV."""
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
        cv2.circle(img, px(*start_ne), 6, (0, 255, 0), 2)
        n0, e0 = start_ne
        half = 50.0
        cv2.rectangle(img, px(n0 + half, e0 - half), px(n0 - half, e0 + half), (255, 255, 255), 1)
    if target_ne is not None:
        cv2.drawMarker(img, px(*target_ne), (0, 0, 255), cv2.MARKER_STAR, 18, 2)
    return img


def write_preview(seed: int, out_dir: Path, kind: str | None = None) -> list[Path]:
    """Generate the first episode of scene ``seed`` and write its four views and the top-down map."""
    from sim.bench.episodes import _episodes_for_scene
    from sim.render import make_renderer
    from sim.world.generator import SCENE_KINDS, generate_scene

    kind = kind or sorted(SCENE_KINDS)[seed % len(SCENE_KINDS)]
    scene = generate_scene(seed, kind)
    episodes = _episodes_for_scene(seed, kind, 0, 1, f"preview{seed}")
    if not episodes:
        raise RuntimeError(f"scene {seed} ({kind}): no feasible episode could be placed")
    ep = episodes[0]
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    with make_renderer(scene) as renderer:
        views = renderer.render(ep.start_pose)
    for name, frame in views.frames.items():
        rgb = out_dir / f"{name}_rgb.png"
        cv2.imwrite(str(rgb), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        depth = out_dir / f"{name}_depth.png"
        d = np.clip(frame.depth_m / frame.max_range_m, 0.0, 1.0)
        cv2.imwrite(str(depth), cv2.applyColorMap((255 * (1.0 - d)).astype(np.uint8), cv2.COLORMAP_VIRIDIS))
        ids = out_dir / f"{name}_ids.png"
        assert frame.instance_id is not None
        cv2.imwrite(str(ids), _ids_to_color(frame.instance_id))
        written += [rgb, depth, ids]
    top = out_dir / "top_down.png"
    s = ep.start_pose
    cv2.imwrite(str(top), top_down_map(scene, (s.north_m, s.east_m), ep.target_ned[:2]))
    written.append(top)
    info = out_dir / "episode.txt"
    info.write_text(
        f"scene {seed} ({kind}); target {ep.true_name} ({ep.size_string}): {ep.description}\n"
        f"start {s}\ngeodesic {ep.geodesic_distance_m:.1f} m, euclidean {ep.euclidean_distance_m:.1f} m\n"
    )
    written.append(info)
    return written
