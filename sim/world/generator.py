"""Seedable procedural scenes: terrain with surfaces and relief, roads, buildings, trees, catalogue objects.

``generate_scene(seed, kind)`` draws everything from one ``numpy.random.Generator(PCG64(seed))``, so the
same seed (and kind) always gives the same scene. Layout per kind comes from ``GeneratorConfig.kinds``:
cluttered kinds have dense, tall buildings along a road grid and narrow lanes; open kinds are sparse and
low. Catalogue objects are placed mostly in their supportive contexts (a surface, next to a building,
a tree or another object), a share of them anywhere else; confusers of placed categories are added.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.geometry import GridMap
from sim.world.catalogue import CATEGORIES, COLOR_RGB, build_object, draw_instance
from sim.world.config import GeneratorConfig, KindProfile, TreeShape
from sim.world.scene import (
    FIRST_OBJECT_ID,
    SCENE_KINDS,
    SURFACE_NAMES,
    ObjectKind,
    Primitive,
    PrimitiveKind,
    Scene,
    SceneObject,
    Terrain,
)

__all__ = ["SCENE_KINDS", "generate_scene"]

F64 = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
SURFACE_INDEX = {name: i for i, name in enumerate(SURFACE_NAMES)}
_ROAD, _SIDEWALK, _WATER = SURFACE_INDEX["road"], SURFACE_INDEX["sidewalk"], SURFACE_INDEX["water"]
_SURFACE_SET = frozenset(SURFACE_NAMES)


@dataclass(frozen=True, slots=True)
class _Segment:
    """A straight piece of road (with sidewalks) or footpath."""

    n0: float
    e0: float
    n1: float
    e1: float
    width_m: float
    sidewalk_m: float
    surface: int

    @property
    def yaw_deg(self) -> float:
        return math.degrees(math.atan2(self.e1 - self.e0, self.n1 - self.n0))

    @property
    def length_m(self) -> float:
        return math.hypot(self.n1 - self.n0, self.e1 - self.e0)


def _value_noise(rng: np.random.Generator, north: F64, east: F64, wavelength_m: float) -> F64:
    """Smooth noise in [-1, 1] over the given points: random lattice values, smoothstep interpolation."""
    u = (north - north.min()) / wavelength_m
    v = (east - east.min()) / wavelength_m
    lattice = rng.uniform(-1.0, 1.0, size=(int(u.max()) + 2, int(v.max()) + 2))
    i, j = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - i, v - j
    su, sv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    top = lattice[i, j] * (1 - sv) + lattice[i, j + 1] * sv
    bottom = lattice[i + 1, j] * (1 - sv) + lattice[i + 1, j + 1] * sv
    return top * (1 - su) + bottom * su


def _dilate(mask: BoolArray, cells: int) -> BoolArray:
    """Square dilation of a 2-D mask by ``cells`` (separable shifts)."""
    out = mask.copy()
    for axis in (0, 1):
        grown = out.copy()
        for k in range(1, cells + 1):
            lo = [slice(None), slice(None)]
            hi = [slice(None), slice(None)]
            lo[axis], hi[axis] = slice(k, None), slice(None, -k)
            grown[tuple(lo)] |= out[tuple(hi)]
            grown[tuple(hi)] |= out[tuple(lo)]
        out = grown
    return out


class _Layout:
    """The scene under construction: terrain rasters, occupancy of the ground, objects."""

    def __init__(self, seed: int, kind: str, config: GeneratorConfig, rng: np.random.Generator):
        self.seed, self.kind, self.cfg, self.rng = seed, kind, config, rng
        self.profile: KindProfile = config.kinds[kind]
        self.grid = GridMap.around(0.0, 0.0, config.half_extent_m, config.terrain_cell_m)
        self.north, self.east = self.grid.cell_centers()
        shape = self.grid.shape
        self.surface = np.full(shape, SURFACE_INDEX[self.profile.base_surface], dtype=np.uint8)
        self.heights = np.zeros(shape)
        self.final_heights = np.zeros(shape, dtype=np.float32)
        self.road_yaw = np.zeros(shape)
        self.reserved = np.zeros(shape, dtype=bool)
        """Roads, sidewalks, paths, plazas and ponds: kept free of buildings."""
        self.taken = np.zeros(shape, dtype=bool)
        """Ground covered by a building, a tree trunk or a catalogue object (plus clearance)."""
        self.building = np.zeros(shape, dtype=bool)
        self.tree = np.zeros(shape, dtype=bool)
        self.parcel_color = np.zeros((*shape, 3), dtype=np.float64)
        self.parcel = np.zeros(shape, dtype=bool)
        self.segments: list[_Segment] = []
        self.grid_yaw_deg: float | None = None
        """Direction of the road grid (grid layouts): infill buildings align with it."""
        self._near_cache: dict[str, BoolArray] = {}
        self.objects: list[SceneObject] = []
        self.placed: dict[str, list[tuple[float, float]]] = {}
        self.ground: Scene | None = None
        inner = config.half_extent_m - config.placement_margin_m
        self.inner = (np.abs(self.north) <= inner) & (np.abs(self.east) <= inner)

    # -------------------------------------------------------------------------------- helpers
    def uniform(self, bounds: tuple[float, float]) -> float:
        return float(self.rng.uniform(bounds[0], bounds[1]))

    def choice(self, options: tuple[str, ...]) -> str:
        return options[int(self.rng.integers(len(options)))]

    def window(self, lo_n: float, lo_e: float, hi_n: float, hi_e: float) -> tuple[int, int, int, int] | None:
        """Cell index bounds (i0, i1, j0, j1) of a world rectangle clipped to the grid; None if outside."""
        ii, jj = self.grid.world_to_cell(np.array((lo_n, hi_n)), np.array((lo_e, hi_e)))
        rows, cols = self.grid.shape
        i0, i1 = max(int(ii[0]), 0), min(int(ii[1]), rows - 1)
        j0, j1 = max(int(jj[0]), 0), min(int(jj[1]), cols - 1)
        return None if i0 > i1 or j0 > j1 else (i0, i1, j0, j1)

    def rect_cells(
        self, n: float, e: float, length: float, width: float, yaw_deg: float, margin: float
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Cells whose centres lie in a yawed rectangle grown by ``margin`` (always the centre cell)."""
        radius = 0.5 * math.hypot(length, width) + margin
        window = self.window(n - radius, e - radius, n + radius, e + radius)
        ci, cj = self.grid.world_to_cell(n, e)
        if window is None:
            return np.array([int(ci)]), np.array([int(cj)])
        i0, i1, j0, j1 = window
        dn = self.north[i0 : i1 + 1, j0 : j1 + 1] - n
        de = self.east[i0 : i1 + 1, j0 : j1 + 1] - e
        c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
        inside = (np.abs(c * dn + s * de) <= 0.5 * length + margin) & (
            np.abs(-s * dn + c * de) <= 0.5 * width + margin
        )
        ii, jj = np.nonzero(inside)
        ii, jj = ii + i0, jj + j0
        if self.grid.in_bounds(ci, cj):
            ii, jj = np.append(ii, int(ci)), np.append(jj, int(cj))
        return ii, jj

    def within(self, n: float, e: float, length: float, width: float) -> bool:
        """Whether a footprint lies inside the scene."""
        reach = 0.5 * math.hypot(length, width)
        return max(abs(n), abs(e)) + reach <= self.cfg.half_extent_m

    def ground_under(
        self, n: float, e: float, length: float, width: float, yaw_deg: float
    ) -> tuple[float, float]:
        """(lowest, highest) ground under a footprint, sampled at the terrain resolution (edges included).

        Bases sit at the lowest ground, so that an object never floats.
        """
        assert self.ground is not None
        cell = self.cfg.terrain_cell_m
        xs = np.linspace(-0.5, 0.5, max(math.ceil(length / cell) + 1, 3)) * length
        ys = np.linspace(-0.5, 0.5, max(math.ceil(width / cell) + 1, 3)) * width
        x, y = np.meshgrid(xs, ys, indexing="ij")
        c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
        heights = self.ground.ground_up_m(n + c * x - s * y, e + s * x + c * y)
        return float(np.min(heights)), float(np.max(heights))

    def next_id(self) -> int:
        return FIRST_OBJECT_ID + len(self.objects)

    def color(self, word: str) -> tuple[int, int, int]:
        jitter = self.cfg.color_jitter
        offset = self.rng.integers(-jitter, jitter + 1, size=3)
        rgb = np.clip(np.array(COLOR_RGB[word]) + offset, 0, 255)
        return int(rgb[0]), int(rgb[1]), int(rgb[2])

    # -------------------------------------------------------------------------------- terrain
    def paint_terrain(self) -> None:
        p, cfg = self.profile, self.cfg
        detail = cfg.relief_detail_share
        relief = (1 - detail) * _value_noise(self.rng, self.north, self.east, p.relief_wavelength_m)
        relief += detail * _value_noise(self.rng, self.north, self.east, p.relief_wavelength_m / 3.0)
        self.heights = 0.5 * p.relief_m * relief
        base = SURFACE_INDEX[p.base_surface]
        for name in p.patch_surfaces:
            noise = _value_noise(self.rng, self.north, self.east, cfg.patch_wavelength_m)
            cut = np.quantile(noise, 1.0 - p.patch_fraction)
            self.surface[(noise > cut) & (self.surface == base)] = SURFACE_INDEX[name]
        for _ in range(p.field_parcels):
            n, e = (
                self.uniform((-cfg.half_extent_m, cfg.half_extent_m)),
                self.uniform((-cfg.half_extent_m, cfg.half_extent_m)),
            )
            ii, jj = self.rect_cells(
                n,
                e,
                self.uniform(p.parcel_size_m),
                self.uniform(p.parcel_size_m),
                self.uniform((-p.grid_rotation_deg, p.grid_rotation_deg)),
                0.0,
            )
            self.surface[ii, jj] = SURFACE_INDEX["field"]
            self.parcel[ii, jj] = True
            self.parcel_color[ii, jj] = cfg.crop_colors[int(self.rng.integers(len(cfg.crop_colors)))]
        for _ in range(p.plaza_count):
            lim = 0.6 * cfg.half_extent_m
            n, e = self.uniform((-lim, lim)), self.uniform((-lim, lim))
            size = self.uniform(p.plaza_size_m)
            ii, jj = self.rect_cells(
                n, e, size, size * self.uniform((0.7, 1.0)), self.uniform((-45.0, 45.0)), 0.0
            )
            self.surface[ii, jj] = SURFACE_INDEX["plaza"]
            self.reserved[ii, jj] = True
            self.parcel[ii, jj] = False

    def paint_roads(self) -> None:
        p = self.profile

        def width():
            return self.uniform(p.road_width_m)

        if p.road_layout == "grid":
            rotation = self.uniform((-p.grid_rotation_deg, p.grid_rotation_deg))
            self.grid_yaw_deg = rotation
            for family_deg in (rotation, rotation + 90.0):
                for offset in self._grid_offsets():
                    yaw = family_deg + self.uniform((-p.line_jitter_deg, p.line_jitter_deg))
                    self.segments.append(self._line(offset, family_deg, yaw, width(), p.sidewalk_width_m))
        elif p.road_layout == "sparse":
            for _ in range(p.road_count):
                offset = self.uniform((-0.4, 0.4)) * self.cfg.half_extent_m
                yaw = self.uniform((-180.0, 180.0))
                self.segments.append(self._line(offset, yaw, yaw, width(), p.sidewalk_width_m))
        elif p.road_layout == "winding":
            for _ in range(p.road_count):
                self.segments += self._winding(True, width(), p.sidewalk_width_m, _ROAD)
        for _ in range(p.path_count):
            self.segments += self._winding(False, p.path_width_m, 0.0, SURFACE_INDEX["gravel"])
        for pass_sidewalk in (True, False):
            for seg in self.segments:
                self._paint_segment(seg, pass_sidewalk)
        for _ in range(p.pond_count):
            self._pond()

    def _grid_offsets(self) -> Iterator[float]:
        reach = 1.5 * self.cfg.half_extent_m
        offset = -reach + self.uniform((0.0, self.profile.road_spacing_m[1]))
        while offset < reach:
            yield offset
            offset += self.uniform(self.profile.road_spacing_m)

    def _line(
        self, offset: float, normal_deg: float, yaw_deg: float, width: float, sidewalk: float
    ) -> _Segment:
        """A road across the whole scene through the point ``offset`` along the normal of ``normal_deg``."""
        a, y = math.radians(normal_deg), math.radians(yaw_deg)
        pn, pe = -math.sin(a) * offset, math.cos(a) * offset
        reach = 1.6 * self.cfg.half_extent_m
        dn, de = math.cos(y) * reach, math.sin(y) * reach
        return _Segment(pn - dn, pe - de, pn + dn, pe + de, width, sidewalk, _ROAD)

    def _winding(self, from_edge: bool, width: float, sidewalk: float, surface: int) -> list[_Segment]:
        p, half = self.profile, self.cfg.half_extent_m
        if from_edge:
            angle = self.uniform((-math.pi, math.pi))
            n, e = -math.cos(angle) * half * 1.1, -math.sin(angle) * half * 1.1
            heading = math.degrees(angle) + self.uniform((-30.0, 30.0))
        else:
            n, e = self.uniform((-0.7 * half, 0.7 * half)), self.uniform((-0.7 * half, 0.7 * half))
            heading = self.uniform((-180.0, 180.0))
        out = []
        for _ in range(int(3 * half / p.winding_step_m)):
            h = math.radians(heading)
            n1, e1 = n + math.cos(h) * p.winding_step_m, e + math.sin(h) * p.winding_step_m
            out.append(_Segment(n, e, n1, e1, width, sidewalk, surface))
            n, e = n1, e1
            if max(abs(n), abs(e)) > 1.2 * half:
                break
            heading += self.uniform((-p.winding_turn_deg, p.winding_turn_deg))
        return out

    def _paint_segment(self, seg: _Segment, sidewalk_pass: bool) -> None:
        half_w = 0.5 * seg.width_m + (seg.sidewalk_m if sidewalk_pass else 0.0)
        if sidewalk_pass and seg.sidewalk_m <= 0:
            return
        lo_n, hi_n = min(seg.n0, seg.n1) - half_w, max(seg.n0, seg.n1) + half_w
        lo_e, hi_e = min(seg.e0, seg.e1) - half_w, max(seg.e0, seg.e1) + half_w
        window = self.window(lo_n, lo_e, hi_n, hi_e)
        if window is None:
            return
        i0, i1, j0, j1 = window
        win = (slice(i0, i1 + 1), slice(j0, j1 + 1))
        dn, de = seg.n1 - seg.n0, seg.e1 - seg.e0
        t = np.clip(
            ((self.north[win] - seg.n0) * dn + (self.east[win] - seg.e0) * de)
            / max(dn * dn + de * de, 1e-12),
            0,
            1,
        )
        dist = np.hypot(self.north[win] - (seg.n0 + t * dn), self.east[win] - (seg.e0 + t * de))
        inside = dist <= half_w
        if sidewalk_pass:
            surface = np.where(inside, _SIDEWALK, self.surface[win])
        elif seg.surface == _ROAD:
            surface = np.where(inside, _ROAD, self.surface[win])
        else:  # footpaths do not cross roads and sidewalks
            inside &= (self.surface[win] != _ROAD) & (self.surface[win] != _SIDEWALK)
            surface = np.where(inside, seg.surface, self.surface[win])
        self.surface[win] = surface
        self.road_yaw[win] = np.where(inside, seg.yaw_deg, self.road_yaw[win])
        self.reserved[win] |= inside
        self.parcel[win] &= ~inside

    def _pond(self) -> None:
        half = 0.6 * self.cfg.half_extent_m
        n, e, radius = (
            self.uniform((-half, half)),
            self.uniform((-half, half)),
            self.uniform(self.profile.pond_radius_m),
        )
        disc = (np.hypot(self.north - n, self.east - e) <= radius) & ~self.reserved
        if disc.any():
            self.heights[disc] = self.heights[disc].min() - self.profile.pond_depth_m
            self.surface[disc] = _WATER
            self.reserved |= disc

    def freeze_ground(self) -> None:
        """Fix the heights: from here on object bases are computed on the final terrain."""
        self.final_heights = self.heights.astype(np.float32)
        self.final_heights.setflags(write=False)
        self.ground = Scene(
            self.seed,
            SCENE_KINDS[self.kind],
            self.kind,
            self.cfg.half_extent_m,
            self._terrain(np.zeros((*self.grid.shape, 3), dtype=np.uint8)),
            (),
        )

    def _terrain(self, colors: npt.NDArray[np.uint8]) -> Terrain:
        surface = self.surface.copy()
        surface.setflags(write=False)
        colors.setflags(write=False)
        return Terrain(
            self.grid.origin_north_m,
            self.grid.origin_east_m,
            self.grid.resolution_m,
            self.final_heights,
            surface,
            colors,
            SURFACE_NAMES,
        )

    def terrain_colors(self) -> npt.NDArray[np.uint8]:
        cfg = self.cfg
        palette = np.array([cfg.surface_colors[name] for name in SURFACE_NAMES], dtype=np.float64)
        base = np.where(self.parcel[..., None], self.parcel_color, palette[self.surface])
        shade = 1.0 + cfg.surface_color_variation * _value_noise(
            self.rng, self.north, self.east, cfg.surface_color_wavelength_m
        )
        noise = self.rng.integers(-cfg.surface_color_noise, cfg.surface_color_noise + 1, size=base.shape)
        return np.clip(base * shade[..., None] + noise, 0, 255).astype(np.uint8)

    # -------------------------------------------------------------------------------- buildings
    def place_buildings(self) -> None:
        p = self.profile
        for seg in self.segments:
            if seg.surface != _ROAD or p.lot_fill_probability <= 0:
                continue
            for side in (1.0, -1.0):
                along = self.uniform((0.0, p.lot_gap_m[1]))
                while along < seg.length_m and len(self.objects) < p.max_buildings:
                    lot, depth = self.uniform(p.lot_width_m), self.uniform(p.lot_depth_m)
                    if self.rng.uniform() < p.lot_fill_probability:
                        offset = (
                            0.5 * seg.width_m + seg.sidewalk_m + self.uniform(p.lot_setback_m) + 0.5 * depth
                        )
                        self._building_on_road(seg, along + 0.5 * lot, side * offset, lot, depth, -side)
                    along += lot + self.uniform(p.lot_gap_m)
        scattered = 0
        for _ in range(p.scattered_buildings * self.cfg.placement_attempts):
            if scattered >= p.scattered_buildings or len(self.objects) >= p.max_buildings:
                break
            half = self.cfg.half_extent_m - self.cfg.placement_margin_m
            n, e = self.uniform((-half, half)), self.uniform((-half, half))
            lot, depth = self.uniform(p.lot_width_m), self.uniform(p.lot_depth_m)
            front = 1.0 if self.rng.uniform() < 0.5 else -1.0
            if self.grid_yaw_deg is None:
                yaw = self.uniform((-180.0, 180.0))
            else:
                yaw = self.grid_yaw_deg + 90.0 * float(self.rng.integers(4))
            scattered += self._try_building(n, e, lot, depth, yaw, front)

    def _building_on_road(
        self, seg: _Segment, along: float, offset: float, lot: float, depth: float, front: float
    ) -> None:
        y = math.radians(seg.yaw_deg)
        un, ue = math.cos(y), math.sin(y)
        n = seg.n0 + un * along - ue * offset
        e = seg.e0 + ue * along + un * offset
        self._try_building(n, e, lot, depth, seg.yaw_deg, front)

    def _try_building(self, n: float, e: float, lot: float, depth: float, yaw: float, front: float) -> bool:
        """A building of ``lot`` x ``depth`` (x along ``yaw``), door on the ``front`` side (+/-1 along y)."""
        if not self.within(n, e, lot, depth):
            return False
        gap = 0.5 * self.profile.lot_gap_m[0]
        ii, jj = self.rect_cells(n, e, lot, depth, yaw, gap)
        if self.reserved[ii, jj].any() or self.taken[ii, jj].any():
            return False
        p, cfg = self.profile, self.cfg
        height = self.uniform(p.building_height_m)
        # Walls reach down to the lowest ground under the footprint (the door included) and up to the wanted
        # height above the highest.
        base, high = self.ground_under(n, e, lot, depth + 2 * cfg.door_size_m[1], yaw)
        top = high + height
        wall, roof = self.choice(p.building_colors), self.choice(p.roof_colors)
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        prims = [
            Primitive(PrimitiveKind.BOX, n, e, base, lot, depth, top - base, yaw, self.color(wall), "wall", 0)
        ]
        roof_rgb = self.color(roof)
        if p.roof_style == "flat":
            k = cfg.flat_roof_inset
            prims.append(
                Primitive(
                    PrimitiveKind.BOX,
                    n,
                    e,
                    top,
                    lot * k,
                    depth * k,
                    self.uniform(cfg.roof_height_m),
                    yaw,
                    roof_rgb,
                    "roof",
                    1,
                )
            )
        else:
            step = 0.5 * height * self.uniform(cfg.pitched_roof_ratio)
            for level, share in enumerate(cfg.pitched_roof_steps):
                prims.append(
                    Primitive(
                        PrimitiveKind.BOX,
                        n,
                        e,
                        top + level * step,
                        lot,
                        depth * share,
                        step,
                        yaw,
                        roof_rgb,
                        "roof",
                        1,
                    )
                )
        door_w, door_d, door_h = cfg.door_size_m
        off = front * (0.5 * depth + 0.5 * door_d)
        prims.append(
            Primitive(
                PrimitiveKind.BOX,
                n - s * off,
                e + c * off,
                base,
                door_w,
                door_d,
                door_h + high - base,
                yaw,
                self.color(cfg.door_color),
                "door",
                2,
            )
        )
        attributes = {"color": wall, "roof": roof, "material": self.choice(p.building_materials)}
        self.objects.append(
            SceneObject(self.next_id(), "building", ObjectKind.BUILDING, tuple(prims), attributes)
        )
        self.taken[ii, jj] = True
        self.building[ii, jj] = True
        return True

    # -------------------------------------------------------------------------------- trees
    def place_trees(self) -> None:
        p = self.profile
        allowed = np.isin(self.surface, [SURFACE_INDEX[s] for s in p.tree_surfaces]) & ~self.parcel
        allowed &= ~(self.reserved & (self.surface != SURFACE_INDEX["plaza"]))
        self._trees(allowed, p.tree_count)
        self._trees(self.surface == _SIDEWALK, p.street_tree_count)

    def _trees(self, allowed: BoolArray, count: int) -> None:
        cells = np.flatnonzero(allowed & self.inner)
        if cells.size == 0 or count <= 0:
            return
        cfg, placed = self.cfg, 0
        for _ in range(count * 3):
            if placed >= count:
                break
            i, j = np.unravel_index(int(cells[int(self.rng.integers(cells.size))]), self.grid.shape)
            n = float(self.north[i, j] + self.rng.uniform(-0.5, 0.5) * cfg.terrain_cell_m)
            e = float(self.east[i, j] + self.rng.uniform(-0.5, 0.5) * cfg.terrain_cell_m)
            conifer = self.rng.uniform() < self.profile.conifer_fraction
            shape: TreeShape = cfg.conifer if conifer else cfg.deciduous
            trunk_d, trunk_h = self.uniform(shape.trunk_diameter_m), self.uniform(shape.trunk_height_m)
            crown_d, crown_h = self.uniform(shape.crown_diameter_m), self.uniform(shape.crown_height_m)
            ci, cj = self.rect_cells(n, e, crown_d, crown_d, 0.0, 0.0)
            ti, tj = self.rect_cells(n, e, trunk_d, trunk_d, 0.0, cfg.tree_clearance_m)
            if self.building[ci, cj].any() or self.taken[ti, tj].any():
                continue
            base = self.ground_under(n, e, trunk_d, trunk_d, 0.0)[0]
            word = self.choice(cfg.conifer_colors if conifer else cfg.deciduous_colors)
            crown_kind = PrimitiveKind.CONE if conifer else PrimitiveKind.CYLINDER
            prims = (
                Primitive(
                    PrimitiveKind.CYLINDER,
                    n,
                    e,
                    base,
                    trunk_d,
                    trunk_d,
                    trunk_h,
                    0.0,
                    self.color("wood"),
                    "trunk",
                    0,
                ),
                Primitive(
                    crown_kind,
                    n,
                    e,
                    base + trunk_h,
                    crown_d,
                    crown_d,
                    crown_h,
                    0.0,
                    self.color(word),
                    "crown",
                    1,
                ),
            )
            attributes = {"species": "conifer" if conifer else "deciduous", "color": word}
            self.objects.append(SceneObject(self.next_id(), "tree", ObjectKind.TREE, prims, attributes))
            self.taken[ti, tj] = True
            self.tree[ti, tj] = True
            placed += 1

    # -------------------------------------------------------------------------------- catalogue
    def place_catalogue(self) -> None:
        cfg = self.cfg
        present = {SURFACE_NAMES[s] for s in np.unique(self.surface[self.inner])}
        weights = {key: self._weight(key, present) for key in CATEGORIES}
        classes = list(cfg.size_class_shares)
        shares = np.array([cfg.size_class_shares[c] for c in classes])
        pools = {
            c: [k for k in CATEGORIES if CATEGORIES[k].size_class.value == c and weights[k] > 0]
            for c in classes
        }
        for _ in range(self.profile.catalogue_count):
            cls = classes[int(self.rng.choice(len(classes), p=shares / shares.sum()))]
            pool = pools[cls]
            if not pool:
                continue
            w = np.array([weights[k] for k in pool])
            self._place(pool[int(self.rng.choice(len(pool), p=w / w.sum()))])
        for key in list(self.placed):
            if self.rng.uniform() < cfg.confuser_probability:
                options = [c for c in CATEGORIES[key].confusers if weights[c] > 0]
                if options:
                    self._place(self.choice(tuple(options)))

    def _weight(self, key: str, present: set[str]) -> float:
        spec = CATEGORIES[key]
        if not any(c in present for c in spec.supportive_contexts):
            return 0.0
        if self.kind in spec.suppressive_contexts:
            return self.cfg.kind_suppress_weight
        return self.cfg.kind_support_weight if self.kind in spec.supportive_contexts else 1.0

    def _context_cells(self, context: str, suppressed: list[int]) -> npt.NDArray[np.int64]:
        """Flat indices of the free cells that realise a supportive context."""
        free = ~self.taken & self.inner
        if context in _SURFACE_SET:
            mask = free & (self.surface == SURFACE_INDEX[context])
            if context == "road":
                mask &= self._curb()
            return np.flatnonzero(mask)
        mask = free & self._near(context) & ~np.isin(self.surface, [*suppressed, _WATER])
        return np.flatnonzero(mask)

    def _curb(self) -> BoolArray:
        """Road cells within the curb band of the road edge (where vehicles park)."""
        if "road" not in self._near_cache:
            band = math.ceil(self.cfg.curb_band_m / self.cfg.terrain_cell_m)
            self._near_cache["road"] = _dilate(self.surface != _ROAD, band)
        return self._near_cache["road"]

    def _near(self, context: str) -> BoolArray:
        """Cells near a building, a tree or a placed object of a category."""
        cells = math.ceil(self.cfg.near_distance_m / self.cfg.terrain_cell_m)
        if context in ("building", "tree"):
            if context not in self._near_cache:
                self._near_cache[context] = _dilate(
                    self.building if context == "building" else self.tree, cells
                )
            return self._near_cache[context]
        source = np.zeros(self.grid.shape, dtype=bool)
        for n, e in self.placed.get(context, []):
            i, j = self.grid.world_to_cell(n, e)
            source[int(i), int(j)] = True
        return _dilate(source, cells)

    def _place(self, key: str) -> None:
        spec, cfg = CATEGORIES[key], self.cfg
        instance = draw_instance(key, self.rng)
        suppressed = [SURFACE_INDEX[c] for c in spec.suppressive_contexts if c in _SURFACE_SET]
        support_surfaces = [SURFACE_INDEX[c] for c in spec.supportive_contexts if c in _SURFACE_SET]
        if self.rng.uniform() < cfg.exception_probability:
            context = None
            bad = [*suppressed, *support_surfaces, _WATER]
            cells = np.flatnonzero(~self.taken & self.inner & ~np.isin(self.surface, bad))
        else:
            options = [
                c
                for c in spec.supportive_contexts
                if c in _SURFACE_SET or c in ("building", "tree") or c in self.placed
            ]
            context = self.choice(tuple(options))
            cells = self._context_cells(context, suppressed)
        if cells.size == 0:
            return
        length, width = instance.length_m, instance.width_m
        for _ in range(cfg.placement_attempts):
            i, j = np.unravel_index(int(cells[int(self.rng.integers(cells.size))]), self.grid.shape)
            n = float(self.north[i, j] + self.rng.uniform(-0.5, 0.5) * cfg.terrain_cell_m)
            e = float(self.east[i, j] + self.rng.uniform(-0.5, 0.5) * cfg.terrain_cell_m)
            if self.surface[i, j] in (_ROAD, _SIDEWALK):
                flip = 180.0 * float(self.rng.integers(2))
                yaw = (
                    float(self.road_yaw[i, j])
                    + flip
                    + self.uniform((-cfg.yaw_jitter_deg, cfg.yaw_jitter_deg))
                )
            else:
                yaw = self.uniform((-180.0, 180.0))
            yaw = (yaw + 180.0) % 360.0 - 180.0
            if not self.within(n, e, length, width):
                continue
            ii, jj = self.rect_cells(n, e, length, width, yaw, cfg.object_margin_m)
            if self.taken[ii, jj].any():
                continue
            fi, fj = self.rect_cells(n, e, length, width, yaw, 0.0)
            under = self.surface[fi, fj]
            if context in _SURFACE_SET:
                if np.any(under != SURFACE_INDEX[context]):
                    continue
            elif np.isin(under, [*suppressed, _WATER]).any():
                continue
            base = self.ground_under(n, e, length, width, yaw)[0]
            offset = self.rng.integers(-cfg.color_jitter, cfg.color_jitter + 1, size=3)
            obj = build_object(
                instance, self.next_id(), n, e, base, yaw, (int(offset[0]), int(offset[1]), int(offset[2]))
            )
            self.objects.append(obj)
            self.taken[ii, jj] = True
            self.placed.setdefault(key, []).append((n, e))
            return

    def scene(self) -> Scene:
        return Scene(
            self.seed,
            SCENE_KINDS[self.kind],
            self.kind,
            self.cfg.half_extent_m,
            self._terrain(self.terrain_colors()),
            tuple(self.objects),
        )


def generate_scene(seed: int, kind: str | None = None, config: GeneratorConfig | None = None) -> Scene:
    """A procedural scene of ``kind`` (drawn from the seed when None); same arguments, same scene."""
    cfg = config if config is not None else GeneratorConfig()
    rng = np.random.Generator(np.random.PCG64(seed))
    kinds = sorted(SCENE_KINDS)
    chosen = kinds[int(rng.integers(len(kinds)))] if kind is None else kind
    if chosen not in SCENE_KINDS:
        raise ValueError(f"unknown scene kind {chosen!r}; allowed: {', '.join(kinds)}")
    layout = _Layout(seed, chosen, cfg, rng)
    layout.paint_terrain()
    layout.paint_roads()
    layout.freeze_ground()
    layout.place_buildings()
    layout.place_trees()
    layout.place_catalogue()
    return layout.scene()
