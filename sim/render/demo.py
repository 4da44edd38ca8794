"""A small hand-made street scene and the sample frames in docs/images.

``python -m sim.render.demo [--out docs/images] [--backend auto]`` writes the frames. The scene
stands in until generated scenes (sim.world) exist; the frames will then be regenerated from those.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from companion.types import CameraFrame, Pose
from sim.render.factory import make_renderer
from sim.render.mesh import SceneLike
from sim.world.scene import ObjectKind, Primitive, PrimitiveKind, SceneObject, Terrain

SURFACES = ("grass", "road", "sidewalk")
GRASS, ROAD, SIDEWALK = range(3)


@dataclass(frozen=True, slots=True)
class DemoScene:
    terrain: Terrain
    objects: tuple[SceneObject, ...]


def _terrain(half_extent_m: float, cell_m: float, seed: int) -> Terrain:
    rng = np.random.default_rng(seed)
    n = round(2 * half_extent_m / cell_m)
    centres = -half_extent_m + (np.arange(n) + 0.5) * cell_m
    north, east = np.meshgrid(centres, centres, indexing="ij")
    surface = np.full((n, n), GRASS, np.uint8)
    surface[np.abs(east) < 4.0] = ROAD
    surface[(np.abs(east) >= 4.0) & (np.abs(east) < 6.5)] = SIDEWALK
    off_street = np.clip((np.abs(east) - 8.0) / 30.0, 0.0, 1.0)
    heights = off_street * (1.5 * np.sin(north / 23.0) + 1.2 * np.cos(east / 17.0) + 1.2)
    palette = np.array([[86, 128, 62], [70, 70, 74], [168, 164, 156]], np.float64)
    colors = palette[surface]
    patches = rng.normal(0.0, 1.0, (n // 8 + 1, n // 8 + 1))
    grass_tone = np.kron(patches, np.ones((8, 8)))[:n, :n]
    colors[surface == GRASS] *= (1.0 + 0.08 * grass_tone[surface == GRASS])[:, None]
    dash = (surface == ROAD) & (np.abs(east) < cell_m) & (np.mod(north, 6.0) < 3.0)
    colors[dash] = (214, 190, 70)
    return Terrain(
        origin_north_m=-half_extent_m,
        origin_east_m=-half_extent_m,
        cell_m=cell_m,
        heights_up_m=heights.astype(np.float32),
        surface=surface,
        colors_rgb=np.clip(colors, 0, 255).astype(np.uint8),
        surface_names=SURFACES,
    )


def _building(
    object_id: int, north: float, east: float, w: float, d: float, h: float, color: tuple[int, int, int]
) -> SceneObject:
    body = Primitive(PrimitiveKind.BOX, north, east, 0.0, d, w, h, color_rgb=color, part="body")
    roof = Primitive(
        PrimitiveKind.BOX,
        north,
        east,
        h,
        d * 0.9,
        w * 0.9,
        0.6,
        color_rgb=(90, 84, 80),
        part="roof",
        part_index=1,
    )
    return SceneObject(object_id, "building", ObjectKind.BUILDING, (body, roof))


def _tree(object_id: int, north: float, east: float, h: float) -> SceneObject:
    trunk = Primitive(
        PrimitiveKind.CYLINDER, north, east, 0.0, 0.4, 0.4, h * 0.4, color_rgb=(96, 70, 48), part="trunk"
    )
    crown = Primitive(
        PrimitiveKind.CONE,
        north,
        east,
        h * 0.3,
        h * 0.45,
        h * 0.45,
        h * 0.7,
        color_rgb=(52, 104, 50),
        part="crown",
        part_index=1,
    )
    return SceneObject(object_id, "tree", ObjectKind.TREE, (trunk, crown))


def _hydrant(object_id: int, north: float, east: float) -> SceneObject:
    red = (196, 32, 28)
    parts = (
        Primitive(PrimitiveKind.CYLINDER, north, east, 0.0, 0.32, 0.32, 0.75, color_rgb=red, part="body"),
        Primitive(
            PrimitiveKind.CONE, north, east, 0.75, 0.36, 0.36, 0.2, color_rgb=red, part="cap", part_index=1
        ),
        Primitive(
            PrimitiveKind.BOX,
            north,
            east,
            0.45,
            0.12,
            0.55,
            0.12,
            color_rgb=(220, 200, 60),
            part="nozzle",
            part_index=2,
        ),
    )
    return SceneObject(
        object_id, "fire_hydrant", ObjectKind.CATALOGUE, parts, {"color": "red", "material": "metal"}
    )


def demo_scene(seed: int = 7, half_extent_m: float = 100.0, cell_m: float = 1.0) -> DemoScene:
    """A street running north with sidewalks, houses on both sides, trees and a red hydrant."""
    rng = np.random.default_rng(seed)
    objects: list[SceneObject] = []
    colors = [(200, 180, 150), (170, 90, 70), (220, 220, 210), (150, 160, 175), (205, 160, 90)]
    for side in (-1.0, 1.0):
        for i, north in enumerate(np.arange(-80.0, 81.0, 16.0)):
            w, d, h = rng.uniform(7, 11), rng.uniform(9, 13), rng.uniform(5, 14)
            east = side * (12.0 + w / 2.0 + rng.uniform(0, 3))
            objects.append(
                _building(len(objects) + 2, float(north), float(east), w, d, h, colors[i % len(colors)])
            )
        for north in np.arange(-76.0, 77.0, 8.0):
            objects.append(
                _tree(len(objects) + 2, float(north + rng.uniform(-1, 1)), side * 8.5, rng.uniform(5, 8))
            )
    for _ in range(40):
        north, east = rng.uniform(-95, 95, 2)
        if abs(east) > 35:
            objects.append(_tree(len(objects) + 2, float(north), float(east), rng.uniform(6, 11)))
    objects.append(_hydrant(len(objects) + 2, 10.0, 5.2))
    return DemoScene(_terrain(half_extent_m, cell_m, seed), tuple(objects))


def depth_preview(frame: CameraFrame) -> npt.NDArray[np.uint8]:
    """A colour-mapped depth image (near = warm), sky black, for looking at (BGR)."""
    scaled = np.clip(frame.depth_m / frame.max_range_m, 0.0, 1.0)
    img = cv2.applyColorMap((255 * (1.0 - scaled) ** 2).astype(np.uint8), cv2.COLORMAP_TURBO)
    img[frame.instance_id == 0] = 0
    return img


SAMPLE_POSES: dict[str, Pose] = {
    "street": Pose(0.0, 2.0, -3.5, 12.0),
    "overview": Pose(-60.0, -25.0, -35.0, 30.0),
}


def write_sample_frames(
    scene: SceneLike, output_dir: str | Path, backend: str = "auto", size: tuple[int, int] = (512, 512)
) -> list[Path]:
    """Street-level front/left/right/down views, an overview, and a depth preview as PNGs."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with make_renderer(scene, backend, rgb_size=size, depth_size=size) as renderer:
        street = renderer.render(SAMPLE_POSES["street"])
        images = {
            f"street_{name}": street[name].rgb[..., ::-1] for name in ("front", "left", "right", "down")
        }
        images["overview_front"] = renderer.render(SAMPLE_POSES["overview"])["front"].rgb[..., ::-1]
        images["street_front_depth"] = depth_preview(street["front"])
    for name, img in images.items():
        path = out / f"render_{name}.png"
        if not cv2.imwrite(str(path), np.ascontiguousarray(img)):
            raise OSError(f"could not write {path}")
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images")
    parser.add_argument("--backend", default="auto")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    for path in write_sample_frames(demo_scene(), args.out, args.backend):
        print(path)


if __name__ == "__main__":
    main()
