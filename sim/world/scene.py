"""The scene format shared by the generator, the renderers, the observer and the collision queries.

Geometry lives in the world frame with NED-aligned horizontal axes and height upwards:
``north_m``, ``east_m``, ``up_m`` (``up_m = -down_m`` of the vehicle pose). Every object is a set of
primitives (parts), so that part–whole confusions are possible.

Instance ids in rendered frames: ``pixel_id = object_id * PARTS_PER_OBJECT + part_index``; 0 is sky,
object 1 is the terrain (part 0 ground, 1 road, 2 sidewalk, ...). Catalogue and scenery objects have
object ids from 2 upwards.
"""

from __future__ import annotations

import base64
import gzip
import io
import json
import math
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from companion.geometry import GridMap

PARTS_PER_OBJECT = 16
SKY_ID = 0
TERRAIN_OBJECT_ID = 1


def encode_instance(object_id: int, part_index: int) -> int:
    if not 0 <= part_index < PARTS_PER_OBJECT:
        raise ValueError(f"part_index must be in [0, {PARTS_PER_OBJECT}), got {part_index}")
    return object_id * PARTS_PER_OBJECT + part_index


def decode_instance(pixel_id: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    ids = np.asarray(pixel_id, dtype=np.int64)
    return ids // PARTS_PER_OBJECT, ids % PARTS_PER_OBJECT


class PrimitiveKind(StrEnum):
    BOX = "box"
    CYLINDER = "cylinder"
    CONE = "cone"


@dataclass(frozen=True, slots=True)
class Primitive:
    """One solid part. ``(north_m, east_m, base_up_m)`` is the centre of its bottom face.

    Box: ``size_x_m`` along the yaw-rotated north axis, ``size_y_m`` along the rotated east axis.
    Cylinder / cone: radius ``size_x_m / 2`` (``size_y_m`` equal); a cone tapers to a point at the top.
    """

    kind: PrimitiveKind
    north_m: float
    east_m: float
    base_up_m: float
    size_x_m: float
    size_y_m: float
    height_m: float
    yaw_deg: float = 0.0
    color_rgb: tuple[int, int, int] = (128, 128, 128)
    part: str = "body"
    part_index: int = 0


class ObjectKind(StrEnum):
    """What an object is in the scene; catalogue objects can be episode targets."""

    CATALOGUE = "catalogue"
    BUILDING = "building"
    TREE = "tree"


@dataclass(frozen=True, slots=True)
class SceneObject:
    object_id: int
    category: str
    kind: ObjectKind
    primitives: tuple[Primitive, ...]
    attributes: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Terrain:
    """A height field with a surface class and colour per cell.

    Cell (i, j) has its centre at ``origin + (i + 0.5, j + 0.5) * cell_m`` (rows north, columns east).
    ``surface`` holds indices into ``surface_names`` (e.g. grass, road, sidewalk, dirt, snow, plaza).
    """

    origin_north_m: float
    origin_east_m: float
    cell_m: float
    heights_up_m: npt.NDArray[np.float32]
    surface: npt.NDArray[np.uint8]
    colors_rgb: npt.NDArray[np.uint8]
    surface_names: tuple[str, ...]


# --------------------------------------------------------------------------------------------------
# Vocabulary shared by the generator, the catalogue contexts and the observer's scene categories
# --------------------------------------------------------------------------------------------------

SURFACE_NAMES: tuple[str, ...] = (
    "grass",
    "road",
    "sidewalk",
    "dirt",
    "field",
    "snow",
    "plaza",
    "gravel",
    "water",
)
"""Terrain surfaces of generated scenes, in surface-index order (the terrain's part index)."""

SCENE_KINDS: dict[str, str] = {
    "farm": "open",
    "park": "open",
    "suburb": "open",
    "winter_town": "open",
    "city_street": "cluttered",
    "downtown": "cluttered",
    "old_town": "cluttered",
    "hillside_village": "cluttered",
}
"""Scene kind -> family (the paper's ablation subset: open and cluttered)."""

FIRST_OBJECT_ID = TERRAIN_OBJECT_ID + 1
SCENE_FORMAT_VERSION = 1

_TERRAIN_ARRAYS = ("heights_up_m", "surface", "colors_rgb")


def terrain_equal(a: Terrain, b: Terrain) -> bool:
    """Field-by-field equality of two terrains, arrays compared by dtype, shape and values."""
    scalars_equal = (a.origin_north_m, a.origin_east_m, a.cell_m, a.surface_names) == (
        b.origin_north_m,
        b.origin_east_m,
        b.cell_m,
        b.surface_names,
    )
    return scalars_equal and all(
        getattr(a, name).dtype == getattr(b, name).dtype
        and np.array_equal(getattr(a, name), getattr(b, name))
        for name in _TERRAIN_ARRAYS
    )


@dataclass(frozen=True, eq=False)
class Scene:
    """A generated world: terrain plus objects; ``==`` compares every field, arrays included."""

    seed: int
    family: str
    kind: str
    half_extent_m: float
    terrain: Terrain
    objects: tuple[SceneObject, ...]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return (
            (self.seed, self.family, self.kind, self.half_extent_m, self.objects)
            == (other.seed, other.family, other.kind, other.half_extent_m, other.objects)
        ) and terrain_equal(self.terrain, other.terrain)

    __hash__ = None  # type: ignore[assignment]

    def ground_up_m(self, north_m: npt.ArrayLike, east_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Bilinear terrain height between cell centres (clamped to the edge cells outside the terrain).

        Returns an array shaped like the broadcast inputs (0-d for scalars: ``float()`` it).
        """
        t = self.terrain
        heights = t.heights_up_m
        rows, cols = heights.shape
        grid = GridMap(t.origin_north_m, t.origin_east_m, t.cell_m, rows, cols)
        n = np.asarray(north_m, dtype=np.float64)
        e = np.asarray(east_m, dtype=np.float64)
        # Cell whose centre is the lower-left corner of the interpolation square around the point.
        i0, j0 = grid.world_to_cell(n - 0.5 * t.cell_m, e - 0.5 * t.cell_m)
        cn, ce = grid.cell_to_world(i0, j0)
        fi = np.clip((n - cn) / t.cell_m, 0.0, 1.0)
        fj = np.clip((e - ce) / t.cell_m, 0.0, 1.0)
        ia, ib = np.clip(i0, 0, rows - 1), np.clip(i0 + 1, 0, rows - 1)
        ja, jb = np.clip(j0, 0, cols - 1), np.clip(j0 + 1, 0, cols - 1)
        h00, h01 = heights[ia, ja].astype(np.float64), heights[ia, jb].astype(np.float64)
        h10, h11 = heights[ib, ja].astype(np.float64), heights[ib, jb].astype(np.float64)
        return (h00 * (1 - fj) + h01 * fj) * (1 - fi) + (h10 * (1 - fj) + h11 * fj) * fi

    def ground_up_at(self, north_m: float, east_m: float) -> float:
        """``ground_up_m`` of one point in plain floats: the same IEEE operations in the same order,
        so the same bits, without numpy's per-call cost on 0-d arrays (the vehicle asks every step)."""
        t = self.terrain
        heights = t.heights_up_m
        rows, cols = heights.shape
        cell = t.cell_m
        i0 = math.floor((north_m - 0.5 * cell - t.origin_north_m) / cell)
        j0 = math.floor((east_m - 0.5 * cell - t.origin_east_m) / cell)
        fi = min(max((north_m - (t.origin_north_m + (i0 + 0.5) * cell)) / cell, 0.0), 1.0)
        fj = min(max((east_m - (t.origin_east_m + (j0 + 0.5) * cell)) / cell, 0.0), 1.0)
        ia, ib = min(max(i0, 0), rows - 1), min(max(i0 + 1, 0), rows - 1)
        ja, jb = min(max(j0, 0), cols - 1), min(max(j0 + 1, 0), cols - 1)
        h00, h01 = float(heights[ia, ja]), float(heights[ia, jb])
        h10, h11 = float(heights[ib, ja]), float(heights[ib, jb])
        return (h00 * (1 - fj) + h01 * fj) * (1 - fi) + (h10 * (1 - fj) + h11 * fj) * fi

    def object(self, object_id: int) -> SceneObject:
        """The object with ``object_id`` (the terrain, id 1, is not an object)."""
        index = object_id - FIRST_OBJECT_ID
        if 0 <= index < len(self.objects) and self.objects[index].object_id == object_id:
            return self.objects[index]
        for obj in self.objects:
            if obj.object_id == object_id:
                return obj
        raise KeyError(f"no object with id {object_id} in scene {self.kind} seed {self.seed}")

    def save(self, path: str | Path) -> None:
        """Write the scene as gzip JSON (arrays base64); the same scene always gives the same bytes."""
        payload = json.dumps(_scene_to_dict(self), sort_keys=True, separators=(",", ":")).encode("utf-8")
        buffer = io.BytesIO()
        with gzip.GzipFile(fileobj=buffer, mode="wb", mtime=0, filename="") as gz:
            gz.write(payload)
        Path(path).write_bytes(buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read a file written by :meth:`save`; the result equals the saved scene."""
        data = json.loads(gzip.decompress(Path(path).read_bytes()).decode("utf-8"))
        version = data.get("format_version")
        if version != SCENE_FORMAT_VERSION:
            raise ValueError(f"{path}: scene format version {version!r}, expected {SCENE_FORMAT_VERSION}")
        return _scene_from_dict(data)


def _array_to_dict(array: npt.NDArray[np.generic]) -> dict[str, object]:
    contiguous = np.ascontiguousarray(array)
    return {
        "dtype": contiguous.dtype.str,
        "shape": list(contiguous.shape),
        "data": base64.b64encode(contiguous.tobytes()).decode("ascii"),
    }


def _array_from_dict(data: dict[str, Any]) -> npt.NDArray[Any]:
    raw = base64.b64decode(str(data["data"]))
    shape = tuple(int(s) for s in data["shape"])
    array = np.frombuffer(raw, dtype=np.dtype(str(data["dtype"]))).reshape(shape).copy()
    array.setflags(write=False)
    return array


_PRIMITIVE_FIELDS = (
    "kind",
    "north_m",
    "east_m",
    "base_up_m",
    "size_x_m",
    "size_y_m",
    "height_m",
    "yaw_deg",
    "color_rgb",
    "part",
    "part_index",
)


def _scene_to_dict(scene: Scene) -> dict[str, object]:
    t = scene.terrain
    return {
        "format_version": SCENE_FORMAT_VERSION,
        "seed": scene.seed,
        "family": scene.family,
        "kind": scene.kind,
        "half_extent_m": scene.half_extent_m,
        "terrain": {
            "origin_north_m": t.origin_north_m,
            "origin_east_m": t.origin_east_m,
            "cell_m": t.cell_m,
            "surface_names": list(t.surface_names),
            **{name: _array_to_dict(getattr(t, name)) for name in _TERRAIN_ARRAYS},
        },
        "objects": [
            {
                "object_id": o.object_id,
                "category": o.category,
                "kind": o.kind.value,
                "attributes": o.attributes,
                # Primitives as rows in _PRIMITIVE_FIELDS order: compact and exact (JSON floats round-trip).
                "primitives": [
                    [
                        p.kind.value,
                        p.north_m,
                        p.east_m,
                        p.base_up_m,
                        p.size_x_m,
                        p.size_y_m,
                        p.height_m,
                        p.yaw_deg,
                        list(p.color_rgb),
                        p.part,
                        p.part_index,
                    ]
                    for p in o.primitives
                ],
            }
            for o in scene.objects
        ],
    }


def _primitive_from_row(row: list[Any]) -> Primitive:
    values: dict[str, Any] = dict(zip(_PRIMITIVE_FIELDS, row, strict=True))
    rgb = values["color_rgb"]
    return Primitive(
        kind=PrimitiveKind(values["kind"]),
        north_m=float(values["north_m"]),
        east_m=float(values["east_m"]),
        base_up_m=float(values["base_up_m"]),
        size_x_m=float(values["size_x_m"]),
        size_y_m=float(values["size_y_m"]),
        height_m=float(values["height_m"]),
        yaw_deg=float(values["yaw_deg"]),
        color_rgb=(int(rgb[0]), int(rgb[1]), int(rgb[2])),
        part=str(values["part"]),
        part_index=int(values["part_index"]),
    )


def _scene_from_dict(data: dict[str, Any]) -> Scene:
    t: dict[str, Any] = data["terrain"]
    terrain = Terrain(
        origin_north_m=float(t["origin_north_m"]),
        origin_east_m=float(t["origin_east_m"]),
        cell_m=float(t["cell_m"]),
        heights_up_m=_array_from_dict(t["heights_up_m"]),
        surface=_array_from_dict(t["surface"]),
        colors_rgb=_array_from_dict(t["colors_rgb"]),
        surface_names=tuple(str(s) for s in t["surface_names"]),
    )
    objects = tuple(
        SceneObject(
            object_id=int(o["object_id"]),
            category=str(o["category"]),
            kind=ObjectKind(o["kind"]),
            primitives=tuple(_primitive_from_row(row) for row in o["primitives"]),
            attributes={str(k): str(v) for k, v in o["attributes"].items()},
        )
        for o in data["objects"]
    )
    return Scene(
        seed=int(data["seed"]),
        family=str(data["family"]),
        kind=str(data["kind"]),
        half_extent_m=float(data["half_extent_m"]),
        terrain=terrain,
        objects=objects,
    )
