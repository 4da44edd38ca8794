"""Parameters of the synthetic camera rig: tessellation, clipping, culling and the look of the frames.

Geometry-relevant fields (tessellation, near plane) change depth; the shading fields change only RGB.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from companion.configbase import StrictModel

RGB = tuple[int, int, int]


class ShadingConfig(StrictModel):
    """How RGB frames look: sun, sky, fog, ground texture and shadows (never affects depth or ids)."""

    sun_azimuth_deg: float = 135.0
    """Compass bearing of the sun (0 = north, 90 = east)."""
    sun_elevation_deg: float = Field(45.0, gt=0, le=90)
    """Height of the sun above the horizon."""
    ambient: float = Field(0.42, ge=0, le=1)
    """Sky light on a surface facing straight up (hemispheric ambient term)."""
    ambient_down_fraction: float = Field(0.55, ge=0, le=1)
    """Fraction of ``ambient`` that reaches a surface facing straight down (ground bounce)."""
    diffuse: float = Field(0.68, ge=0)
    """Lambert weight of direct sunlight."""
    shadow_darkening: float = Field(1.0, ge=0, le=1)
    """1 removes all direct sunlight in shadow, 0 disables shadows."""
    shadow_map_size: int = Field(2048, ge=256)
    """Texels per side of the moderngl shadow map (one map per scene, rendered once)."""
    shadow_bias_m: float = Field(0.08, ge=0)
    """Depth bias of the shadow test, against acne on lit surfaces."""
    shadow_normal_offset_m: float = Field(0.05, ge=0)
    """Shadow lookups (GL) and shadow rays (embree) start this far off the surface along its normal."""
    sky_zenith_rgb: RGB = (78, 132, 204)
    sky_horizon_rgb: RGB = (196, 218, 236)
    sky_exponent: float = Field(0.45, gt=0)
    """Sky colour = mix(horizon, zenith, elevation_sin ** sky_exponent)."""
    below_horizon_rgb: RGB = (150, 160, 150)
    """Colour of rays that leave the world below the horizon (past the terrain's edge)."""
    sun_glow: float = Field(0.35, ge=0)
    """Brightening of the sky around the sun."""
    sun_glow_exponent: float = Field(48.0, gt=0)
    fog_start_m: float = Field(120.0, ge=0)
    """Distance where aerial haze starts blending surfaces into the horizon colour."""
    fog_end_m: float = Field(700.0, gt=0)
    fog_max: float = Field(0.75, ge=0, le=1)
    """Haze fraction reached at ``fog_end_m``."""
    ground_noise_fine_m: float = Field(0.6, gt=0)
    """Feature size of the fine procedural ground noise."""
    ground_noise_coarse_m: float = Field(6.0, gt=0)
    """Feature size of the coarse procedural ground noise (mottling of patches)."""
    ground_noise_fine_amplitude: float = Field(0.07, ge=0, le=1)
    ground_noise_coarse_amplitude: float = Field(0.10, ge=0, le=1)
    terrain_edge_sharpness: float = Field(4.0, ge=1)
    """Terrain colours blend between neighbouring cells over 1/sharpness of a cell around the cell
    border: 1 is plain bilinear (soft), large values approach the cell's own colour (crisp but
    stair-stepped along diagonal roads). Instance ids always use the cell."""
    object_noise_amplitude: float = Field(0.04, ge=0, le=1)
    """Subtle texture on objects so that large flat faces do not look like paper."""
    object_noise_m: float = Field(0.35, gt=0)


class RenderConfig(StrictModel):
    """Tessellation, clipping and performance knobs shared by both backends."""

    cylinder_segments: int = Field(16, ge=6, le=128)
    """Facets around cylinders and cones; the polygon's mean radial distance equals the true radius
    (16 facets: surface within -0.7 % / +1.3 % of the radius)."""
    near_m: float = Field(0.05, gt=0)
    """Near clipping distance (z along the optical axis)."""
    color_far_m: float = Field(1500.0, gt=0)
    """Far clipping distance of the colour pass (geometry beyond the depth range still shows in RGB)."""
    terrain_tile_cells: int = Field(32, ge=1)
    """Terrain is split into square tiles of this many cells (frustum culling, simplification)."""
    terrain_tolerance_m: float = Field(0.2, ge=0)
    """A terrain tile is triangulated coarser (steps tile, tile/2, ... cells) while its surface stays
    within this height of the full-resolution one at every cell centre (flat tiles: two triangles).
    0.2 m is a fifth of a belief cell and under the coverage raster's 0.5 m; against 0.03 m it cuts
    the terrain of a generated scene from 14800 to 1750 triangles, a third of a depth set on
    llvmpipe (#16)."""
    terrain_skirt_m: float = Field(0.2, ge=0)
    """Depth of the skirts that close cracks between tiles of different steps (>= the tolerance)."""
    object_sort_tile_m: float = Field(25.0, gt=0)
    """Objects are stored tile by tile (this size) so that visible objects form few draw ranges."""
    cull_merge_gap_triangles: int = Field(1000, ge=0)
    """Visible draw ranges closer than this many triangles are merged (a draw call costs more)."""
    lp_num_threads: int = Field(1, ge=0)
    """LP_NUM_THREADS given to Mesa llvmpipe unless already set: 1 leaves a core for the rest of the
    stack (measured ~105 vs ~140 four-view sets/s at 256x192 on 2 cores); 0 means all cores."""
    view_cache_sets: int = Field(0, ge=0)
    """Four-view sets kept for poses met again (0: none). The scene is static and rendering
    deterministic, so a pose met again gives the same images: returned without rendering, in new
    frames with the new timestamp, read-only. Only a vehicle that lands exactly on its commanded
    poses meets one again (the benchmark's kinematic vehicle: ``sim.bench.runner``); a flown one never
    does. About 2 MiB a set at 256x256 depth + ids, 5 MiB with 512x512 RGB."""
    shading: ShadingConfig = ShadingConfig()

    @model_validator(mode="after")
    def _skirt_covers_tolerance(self) -> RenderConfig:
        if self.terrain_skirt_m < self.terrain_tolerance_m:
            raise ValueError("terrain_skirt_m must be >= terrain_tolerance_m (or cracks can open)")
        return self
