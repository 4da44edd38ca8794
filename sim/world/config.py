"""Tuning of the procedural world: scene layout per kind, catalogue size classes, geometry queries.

Every number that shapes a generated scene or a collision/geodesic query lives here; the generator,
the catalogue and the collision module read them from these models.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from companion.configbase import StrictModel

Range = tuple[float, float]


class KindProfile(StrictModel):
    """How one scene kind is laid out (all lengths in metres)."""

    relief_m: float = Field(ge=0)
    """Peak-to-peak amplitude of the smooth terrain relief."""
    relief_wavelength_m: float = Field(gt=0)
    """Lattice spacing of the relief's main noise octave (how far apart hills are)."""
    base_surface: str
    """Surface of the ground before patches, roads and plazas are painted."""
    patch_surfaces: tuple[str, ...] = ()
    """Secondary surfaces painted as smooth-noise patches over the base surface."""
    patch_fraction: float = Field(0.15, ge=0, le=1)
    """Share of the ground each patch surface covers."""
    field_parcels: int = Field(0, ge=0)
    """Rectangular crop parcels (surface ``field``), each with its own crop colour."""
    parcel_size_m: Range = (25.0, 60.0)
    road_layout: Literal["grid", "sparse", "winding", "none"] = "none"
    road_spacing_m: Range = (40.0, 60.0)
    """Grid layout: distance between parallel roads."""
    road_count: int = Field(0, ge=0)
    """Sparse and winding layouts: number of roads."""
    road_width_m: Range = (7.0, 9.0)
    sidewalk_width_m: float = Field(2.5, ge=0)
    grid_rotation_deg: float = Field(45.0, ge=0)
    """The road grid is rotated by an angle drawn in +/- this."""
    line_jitter_deg: float = Field(0.0, ge=0)
    """Each grid road deviates from its family's direction by up to this (irregular old towns)."""
    winding_step_m: float = Field(20.0, gt=0)
    winding_turn_deg: float = Field(25.0, ge=0)
    path_count: int = Field(0, ge=0)
    """Winding footpaths (gravel), e.g. through a park."""
    path_width_m: float = Field(2.5, gt=0)
    plaza_count: int = Field(0, ge=0)
    plaza_size_m: Range = (14.0, 26.0)
    pond_count: int = Field(0, ge=0)
    pond_radius_m: Range = (6.0, 12.0)
    pond_depth_m: float = Field(0.4, ge=0)
    """A pond's water surface lies this far below the lowest ground around it."""
    lot_width_m: Range = (8.0, 14.0)
    """Width of a building lot along its road."""
    lot_depth_m: Range = (8.0, 14.0)
    lot_gap_m: Range = (0.5, 2.0)
    """Gap between neighbouring lots along a road."""
    lot_setback_m: Range = (0.5, 2.0)
    """Distance of the facade from the sidewalk edge."""
    lot_fill_probability: float = Field(0.9, ge=0, le=1)
    building_height_m: Range = (8.0, 20.0)
    roof_style: Literal["flat", "pitched"] = "flat"
    max_buildings: int = Field(200, ge=0)
    scattered_buildings: int = Field(0, ge=0)
    """Buildings placed off the roads (farmsteads, pavilions)."""
    tree_count: int = Field(40, ge=0)
    street_tree_count: int = Field(0, ge=0)
    """Trees on sidewalks."""
    tree_surfaces: tuple[str, ...] = ("grass",)
    conifer_fraction: float = Field(0.3, ge=0, le=1)
    catalogue_count: int = Field(70, ge=0)
    """Catalogue objects drawn for the scene before confusers are added."""
    building_colors: tuple[str, ...] = ("beige", "cream", "white", "light gray", "tan", "terracotta")
    roof_colors: tuple[str, ...] = ("dark gray", "charcoal", "brown", "terracotta")
    building_materials: tuple[str, ...] = ("concrete", "brick", "stucco")


def _profiles() -> dict[str, KindProfile]:
    return {
        "farm": KindProfile(
            relief_m=3.0,
            relief_wavelength_m=70.0,
            base_surface="grass",
            patch_surfaces=("dirt",),
            patch_fraction=0.1,
            field_parcels=9,
            road_layout="sparse",
            road_count=1,
            road_width_m=(6.0, 7.0),
            sidewalk_width_m=0.0,
            path_count=2,
            path_width_m=3.0,
            lot_fill_probability=0.25,
            lot_width_m=(10.0, 16.0),
            lot_depth_m=(8.0, 12.0),
            lot_gap_m=(15.0, 40.0),
            lot_setback_m=(6.0, 12.0),
            building_height_m=(4.0, 8.0),
            roof_style="pitched",
            scattered_buildings=8,
            tree_count=70,
            tree_surfaces=("grass", "dirt"),
            conifer_fraction=0.3,
            catalogue_count=60,
            building_colors=("white", "cream", "beige", "red", "brown"),
            roof_colors=("dark gray", "red", "brown", "silver"),
        ),
        "park": KindProfile(
            relief_m=2.5,
            relief_wavelength_m=50.0,
            base_surface="grass",
            patch_surfaces=("dirt",),
            patch_fraction=0.06,
            road_layout="sparse",
            road_count=1,
            road_width_m=(6.5, 8.0),
            sidewalk_width_m=2.5,
            path_count=5,
            path_width_m=3.0,
            plaza_count=2,
            plaza_size_m=(14.0, 22.0),
            pond_count=1,
            pond_radius_m=(8.0, 14.0),
            lot_fill_probability=0.2,
            lot_gap_m=(20.0, 50.0),
            lot_setback_m=(4.0, 8.0),
            building_height_m=(3.5, 7.0),
            roof_style="pitched",
            scattered_buildings=3,
            tree_count=150,
            tree_surfaces=("grass",),
            conifer_fraction=0.25,
            catalogue_count=70,
        ),
        "suburb": KindProfile(
            relief_m=2.0,
            relief_wavelength_m=80.0,
            base_surface="grass",
            patch_surfaces=("dirt",),
            patch_fraction=0.04,
            road_layout="grid",
            road_spacing_m=(45.0, 60.0),
            road_width_m=(6.5, 8.0),
            sidewalk_width_m=2.0,
            grid_rotation_deg=45.0,
            plaza_count=1,
            lot_width_m=(9.0, 13.0),
            lot_depth_m=(9.0, 12.0),
            lot_gap_m=(5.0, 10.0),
            lot_setback_m=(4.0, 7.0),
            lot_fill_probability=0.75,
            building_height_m=(5.0, 9.0),
            roof_style="pitched",
            max_buildings=90,
            tree_count=70,
            street_tree_count=25,
            tree_surfaces=("grass",),
            conifer_fraction=0.3,
            catalogue_count=70,
            building_colors=("white", "cream", "beige", "light blue", "pale yellow", "light gray", "tan"),
        ),
        "winter_town": KindProfile(
            relief_m=3.5,
            relief_wavelength_m=70.0,
            base_surface="snow",
            patch_surfaces=("grass",),
            patch_fraction=0.05,
            road_layout="grid",
            road_spacing_m=(45.0, 65.0),
            road_width_m=(6.5, 8.0),
            sidewalk_width_m=2.0,
            plaza_count=1,
            lot_width_m=(8.0, 12.0),
            lot_depth_m=(8.0, 11.0),
            lot_gap_m=(4.0, 12.0),
            lot_setback_m=(3.0, 6.0),
            lot_fill_probability=0.7,
            building_height_m=(5.0, 10.0),
            roof_style="pitched",
            max_buildings=80,
            tree_count=90,
            tree_surfaces=("snow",),
            conifer_fraction=0.85,
            catalogue_count=65,
            building_colors=("red", "dark red", "cream", "white", "brown", "light gray"),
            roof_colors=("white", "dark gray", "charcoal"),
        ),
        "city_street": KindProfile(
            relief_m=1.5,
            relief_wavelength_m=90.0,
            base_surface="grass",
            patch_surfaces=("gravel",),
            patch_fraction=0.05,
            road_layout="grid",
            road_spacing_m=(55.0, 75.0),
            road_width_m=(8.0, 11.0),
            sidewalk_width_m=3.0,
            grid_rotation_deg=45.0,
            plaza_count=2,
            lot_width_m=(8.0, 15.0),
            lot_depth_m=(10.0, 16.0),
            lot_gap_m=(0.0, 1.0),
            lot_setback_m=(0.0, 0.5),
            lot_fill_probability=0.92,
            building_height_m=(9.0, 28.0),
            max_buildings=170,
            scattered_buildings=20,
            tree_count=20,
            street_tree_count=30,
            tree_surfaces=("grass", "plaza"),
            conifer_fraction=0.1,
            catalogue_count=80,
        ),
        "downtown": KindProfile(
            relief_m=1.0,
            relief_wavelength_m=100.0,
            base_surface="plaza",
            patch_surfaces=("grass",),
            patch_fraction=0.06,
            road_layout="grid",
            road_spacing_m=(50.0, 70.0),
            road_width_m=(9.0, 12.0),
            sidewalk_width_m=3.0,
            grid_rotation_deg=10.0,
            plaza_count=3,
            lot_width_m=(10.0, 20.0),
            lot_depth_m=(12.0, 22.0),
            lot_gap_m=(0.0, 1.5),
            lot_setback_m=(0.0, 1.0),
            lot_fill_probability=0.95,
            building_height_m=(15.0, 45.0),
            max_buildings=170,
            scattered_buildings=30,
            tree_count=12,
            street_tree_count=30,
            tree_surfaces=("grass", "plaza"),
            conifer_fraction=0.05,
            catalogue_count=80,
            building_colors=("light gray", "gray", "light blue", "dark gray", "beige", "white"),
            roof_colors=("dark gray", "charcoal", "gray"),
            building_materials=("glass", "concrete", "steel"),
        ),
        "old_town": KindProfile(
            relief_m=2.0,
            relief_wavelength_m=70.0,
            base_surface="plaza",
            patch_surfaces=("gravel",),
            patch_fraction=0.1,
            road_layout="grid",
            road_spacing_m=(26.0, 38.0),
            road_width_m=(4.0, 5.5),
            sidewalk_width_m=1.0,
            grid_rotation_deg=45.0,
            line_jitter_deg=12.0,
            plaza_count=3,
            plaza_size_m=(14.0, 22.0),
            lot_width_m=(5.0, 9.0),
            lot_depth_m=(7.0, 11.0),
            lot_gap_m=(0.0, 0.5),
            lot_setback_m=(0.0, 0.3),
            lot_fill_probability=0.95,
            building_height_m=(6.0, 15.0),
            roof_style="pitched",
            max_buildings=200,
            tree_count=15,
            tree_surfaces=("grass", "plaza"),
            conifer_fraction=0.1,
            catalogue_count=80,
            building_colors=("cream", "pale yellow", "terracotta", "beige", "white", "tan", "light gray"),
            roof_colors=("terracotta", "brown", "dark red"),
        ),
        "hillside_village": KindProfile(
            relief_m=9.0,
            relief_wavelength_m=90.0,
            base_surface="grass",
            patch_surfaces=("dirt", "gravel"),
            patch_fraction=0.12,
            road_layout="winding",
            road_count=4,
            road_width_m=(4.5, 6.0),
            sidewalk_width_m=1.0,
            winding_step_m=18.0,
            winding_turn_deg=30.0,
            plaza_count=1,
            plaza_size_m=(12.0, 18.0),
            lot_width_m=(6.0, 10.0),
            lot_depth_m=(6.0, 10.0),
            lot_gap_m=(0.5, 2.5),
            lot_setback_m=(0.2, 1.5),
            lot_fill_probability=0.9,
            building_height_m=(4.0, 10.0),
            roof_style="pitched",
            max_buildings=150,
            tree_count=60,
            tree_surfaces=("grass", "dirt"),
            conifer_fraction=0.5,
            catalogue_count=75,
            building_colors=("white", "cream", "beige", "terracotta", "tan", "pale yellow"),
            roof_colors=("terracotta", "brown", "dark gray"),
        ),
    }


_SURFACE_COLORS: dict[str, tuple[int, int, int]] = {
    "grass": (96, 140, 70),
    "road": (70, 70, 74),
    "sidewalk": (165, 162, 155),
    "dirt": (130, 105, 75),
    "field": (170, 160, 90),
    "snow": (235, 238, 242),
    "plaza": (185, 175, 160),
    "gravel": (150, 140, 125),
    "water": (60, 100, 140),
}


class TreeShape(StrictModel):
    """Dimension ranges of one tree type (metres)."""

    trunk_diameter_m: Range
    trunk_height_m: Range
    crown_diameter_m: Range
    crown_height_m: Range


class GeneratorConfig(StrictModel):
    """Procedural scene generation."""

    half_extent_m: float = Field(100.0, gt=0)
    """Scenes span +/- this around (0, 0); an episode's +/-50 m search box must fit well inside."""
    terrain_cell_m: float = Field(1.0, gt=0)
    """Height-field and surface cell size."""
    placement_margin_m: float = Field(8.0, ge=0)
    """Objects keep this far inside the scene edge."""
    kinds: dict[str, KindProfile] = Field(default_factory=_profiles)
    size_class_shares: dict[str, float] = Field(
        default_factory=lambda: {"small": 0.60, "mid": 0.23, "big": 0.17}
    )
    """Share of each size class among the drawn catalogue objects (UAV-ON: 60 / 23 / 18 %)."""
    exception_probability: float = Field(0.12, ge=0, le=1)
    """Share of catalogue objects placed outside their supportive contexts."""
    confuser_probability: float = Field(0.5, ge=0, le=1)
    """Per distinct placed category: chance that one of its confusers is added to the scene."""
    kind_support_weight: float = Field(4.0, gt=0)
    """Draw weight of a category that names the scene kind among its supportive contexts (others: 1)."""
    kind_suppress_weight: float = Field(0.1, ge=0)
    """Draw weight of a category that names the scene kind among its suppressive contexts."""
    placement_attempts: int = Field(40, ge=1)
    """Random positions tried per object before it is dropped."""
    near_distance_m: float = Field(4.0, gt=0)
    """An object is "near" a building, tree or object (a supportive context) within this distance."""
    object_margin_m: float = Field(0.6, ge=0)
    """Free space kept around every placed catalogue object."""
    curb_band_m: float = Field(3.0, gt=0)
    """Vehicles park on the road within this distance of its edge."""
    yaw_jitter_deg: float = Field(6.0, ge=0)
    """Objects aligned with a road deviate from it by up to this."""
    color_jitter: int = Field(10, ge=0)
    """Per-instance random offset (0..255 scale) added to every part colour."""
    surface_color_variation: float = Field(0.12, ge=0)
    """Relative brightness variation of the terrain colour patches."""
    surface_color_wavelength_m: float = Field(12.0, gt=0)
    surface_color_noise: int = Field(4, ge=0)
    """Per-cell random offset (0..255 scale) of the terrain colour."""
    patch_wavelength_m: float = Field(25.0, gt=0)
    """Lattice spacing of the noise that shapes surface patches."""
    relief_detail_share: float = Field(0.25, ge=0, le=1)
    """Share of the relief carried by the finer noise octave (a third of the main wavelength)."""
    tree_clearance_m: float = Field(1.0, ge=0)
    """Free space kept around a tree trunk."""
    conifer_colors: tuple[str, ...] = ("dark green", "green")
    deciduous_colors: tuple[str, ...] = ("green", "olive", "dark green", "pale green")
    door_color: str = "dark brown"
    flat_roof_inset: float = Field(0.9, gt=0, le=1)
    """Flat roof slab size as a share of the wall footprint."""
    pitched_roof_steps: tuple[float, float] = (0.66, 0.33)
    """A pitched roof is two stacked slabs, each this share of the building depth (a stepped gable)."""
    surface_colors: dict[str, tuple[int, int, int]] = Field(default_factory=lambda: dict(_SURFACE_COLORS))
    """Base RGB of each terrain surface."""
    crop_colors: tuple[tuple[int, int, int], ...] = (
        (190, 170, 90),
        (120, 150, 60),
        (140, 110, 75),
        (165, 180, 95),
        (200, 185, 120),
    )
    door_size_m: tuple[float, float, float] = (1.2, 0.15, 2.2)
    """Building door: width along the facade, depth out of it, height."""
    roof_height_m: Range = (0.4, 1.0)
    """Flat roofs: parapet slab height; pitched roofs use pitched_roof_ratio."""
    pitched_roof_ratio: Range = (0.25, 0.4)
    """Pitched roof height as a share of the wall height."""
    conifer: TreeShape = TreeShape(
        trunk_diameter_m=(0.25, 0.45),
        trunk_height_m=(0.8, 2.0),
        crown_diameter_m=(2.5, 5.0),
        crown_height_m=(5.0, 11.0),
    )
    deciduous: TreeShape = TreeShape(
        trunk_diameter_m=(0.3, 0.6),
        trunk_height_m=(2.0, 3.5),
        crown_diameter_m=(3.5, 7.0),
        crown_height_m=(3.0, 6.0),
    )

    @model_validator(mode="after")
    def _check(self) -> GeneratorConfig:
        from sim.world.scene import SCENE_KINDS, SURFACE_NAMES

        if set(self.kinds) != set(SCENE_KINDS):
            raise ValueError(f"kinds must be exactly {sorted(SCENE_KINDS)}, got {sorted(self.kinds)}")
        for name, profile in self.kinds.items():
            surfaces = (profile.base_surface, *profile.patch_surfaces, *profile.tree_surfaces)
            unknown = [s for s in surfaces if s not in SURFACE_NAMES]
            if unknown:
                raise ValueError(f"kinds.{name}: unknown surfaces {unknown}; allowed: {SURFACE_NAMES}")
        if set(self.surface_colors) != set(SURFACE_NAMES):
            raise ValueError(f"surface_colors must name exactly {SURFACE_NAMES}")
        if set(self.size_class_shares) != {"small", "mid", "big"}:
            raise ValueError("size_class_shares needs small, mid and big")
        return self


class CatalogueConfig(StrictModel):
    """Size classes by horizontal footprint (UAV-ON: small <= ~2 m2, mid, big)."""

    small_max_footprint_m2: float = Field(2.0, gt=0)
    mid_max_footprint_m2: float = Field(20.0, gt=0)


class ColliderConfig(StrictModel):
    """Swept-sphere and clearance queries (`SceneCollider`)."""

    bucket_m: float = Field(4.0, gt=0)
    """Cell of the horizontal bucket grid indexing primitives."""
    terrain_sample_m: float = Field(0.25, gt=0)
    """Spacing of the terrain clearance samples along a motion."""
    tolerance_m: float = Field(1e-7, gt=0)
    """Precision of a contact position found by refinement (edges, corners, rims, cones)."""
    refine_samples: int = Field(16, ge=3)
    """Samples per refinement round along the remaining bracket."""


class OccupancyConfig(StrictModel):
    """Voxel occupancy and the geodesic distance (UAV-ON ``info.geodesic_distance``)."""

    cell_m: float = Field(2.0, gt=0)
    ceiling_up_m: float = Field(40.0)
    """Top of the voxel grid (world up)."""
    inflate_m: float = Field(1.0, ge=0)
    """A voxel is occupied when its centre is within this of a primitive or of the ground."""
    goal_snap_max_m: float = Field(12.0, gt=0)
    """Largest distance from the goal to the reachable free voxel the path ends at; beyond: unreachable."""
    line_of_sight_step: float = Field(0.25, gt=0)
    """Path shortening checks free space every this many cells along a shortcut."""
