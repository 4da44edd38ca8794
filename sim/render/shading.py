"""The look of RGB frames, written twice: GLSL for moderngl and NumPy for the embree ray caster.

Both follow one model (keep them in step): hemispheric ambient + Lambert sun with shadows, value-noise
texture (integer hash, identical bits in both), aerial haze towards the horizon colour, and a sky
gradient by ray elevation with a glow around the sun. Colours are in [0, 1] until the final uint8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.render.camera import rgb01, sun_direction_ned
from sim.render.config import ShadingConfig

F64 = npt.NDArray[np.float64]

GLSL_SHADING = """
uniform vec3 u_sun;
uniform vec3 u_sky_zenith;
uniform vec3 u_sky_horizon;
uniform vec3 u_below_horizon;
uniform float u_sky_exponent;
uniform float u_sun_glow;
uniform float u_sun_glow_exponent;

uint hash2(ivec2 c) {
    uvec2 p = uvec2(c);
    uint h = p.x * 0x8da6b343u + p.y * 0xd8163841u;
    h ^= h >> 15;
    h *= 0x2c1b3c6du;
    h ^= h >> 12;
    return h;
}

float cell_value(ivec2 c) { return float(hash2(c) >> 8) / 16777216.0; }

float value_noise(vec2 x) {
    vec2 i = floor(x);
    vec2 f = x - i;
    vec2 w = f * f * (3.0 - 2.0 * f);
    ivec2 c = ivec2(i);
    float a = cell_value(c);
    float b = cell_value(c + ivec2(1, 0));
    float d = cell_value(c + ivec2(0, 1));
    float e = cell_value(c + ivec2(1, 1));
    return mix(mix(a, b, w.x), mix(d, e, w.x), w.y);
}

vec3 sky_color(vec3 ray) {
    float up = -ray.z;
    // One pow for both halves: both sides of a select are computed on llvmpipe.
    vec3 c = mix(u_sky_horizon, up >= 0.0 ? u_sky_zenith : u_below_horizon, pow(abs(up), u_sky_exponent));
    return c + u_sun_glow * pow(max(dot(ray, u_sun), 0.0), u_sun_glow_exponent);
}

#ifdef SURFACE
uniform float u_ambient;
uniform float u_ambient_down;
uniform float u_diffuse;
uniform float u_shadow_darkening;
uniform float u_fog_start;
uniform float u_fog_end;
uniform float u_fog_max;
uniform float u_ground_fine_m;
uniform float u_ground_coarse_m;
uniform float u_ground_fine_amp;
uniform float u_ground_coarse_amp;
uniform float u_object_noise_m;
uniform float u_object_noise_amp;

float ground_texture(vec2 north_east) {
    return 1.0 + u_ground_fine_amp * (2.0 * value_noise(north_east / u_ground_fine_m) - 1.0)
               + u_ground_coarse_amp * (2.0 * value_noise(north_east / u_ground_coarse_m) - 1.0);
}

float object_texture(vec3 p) {
    vec2 q = vec2(p.x + p.z, p.y - p.z) / u_object_noise_m;
    return 1.0 + u_object_noise_amp * (2.0 * value_noise(q) - 1.0);
}

vec3 shade(vec3 base, vec3 n, float visibility, float dist) {
    float lambert = max(dot(n, u_sun), 0.0);
    float hemi = u_ambient * mix(u_ambient_down, 1.0, 0.5 - 0.5 * n.z);
    float lit = 1.0 - u_shadow_darkening * (1.0 - visibility);
    vec3 c = base * (hemi + u_diffuse * lambert * lit);
    return mix(c, u_sky_horizon, u_fog_max * smoothstep(u_fog_start, u_fog_end, dist));
}
#endif
"""


def glsl_uniforms(cfg: ShadingConfig) -> dict[str, float | tuple[float, ...]]:
    """Values of the GLSL_SHADING uniforms (sky ones always, surface ones under SURFACE)."""
    return {
        "u_sun": tuple(float(x) for x in sun_direction_ned(cfg)),
        "u_sky_zenith": rgb01(cfg.sky_zenith_rgb),
        "u_sky_horizon": rgb01(cfg.sky_horizon_rgb),
        "u_below_horizon": rgb01(cfg.below_horizon_rgb),
        "u_sky_exponent": cfg.sky_exponent,
        "u_sun_glow": cfg.sun_glow,
        "u_sun_glow_exponent": cfg.sun_glow_exponent,
        "u_ambient": cfg.ambient,
        "u_ambient_down": cfg.ambient_down_fraction,
        "u_diffuse": cfg.diffuse,
        "u_shadow_darkening": cfg.shadow_darkening,
        "u_fog_start": cfg.fog_start_m,
        "u_fog_end": cfg.fog_end_m,
        "u_fog_max": cfg.fog_max,
        "u_ground_fine_m": cfg.ground_noise_fine_m,
        "u_ground_coarse_m": cfg.ground_noise_coarse_m,
        "u_ground_fine_amp": cfg.ground_noise_fine_amplitude,
        "u_ground_coarse_amp": cfg.ground_noise_coarse_amplitude,
        "u_object_noise_m": cfg.object_noise_m,
        "u_object_noise_amp": cfg.object_noise_amplitude,
    }


def _cell_value(ci: npt.NDArray[np.int64], cj: npt.NDArray[np.int64]) -> F64:
    mask = np.uint64(0xFFFFFFFF)
    px = ci.astype(np.uint64) & mask
    py = cj.astype(np.uint64) & mask
    h = (px * np.uint64(0x8DA6B343) + py * np.uint64(0xD8163841)) & mask
    h ^= h >> np.uint64(15)
    h = (h * np.uint64(0x2C1B3C6D)) & mask
    h ^= h >> np.uint64(12)
    return (h >> np.uint64(8)).astype(np.float64) / 16777216.0


def value_noise(x: F64, y: F64) -> F64:
    """Smooth value noise in [0, 1) (same hash and interpolation as the GLSL ``value_noise``)."""
    fx, fy = np.floor(x), np.floor(y)
    tx, ty = x - fx, y - fy
    wx, wy = tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty)
    ci, cj = fx.astype(np.int64), fy.astype(np.int64)
    a, b = _cell_value(ci, cj), _cell_value(ci + 1, cj)
    d, e = _cell_value(ci, cj + 1), _cell_value(ci + 1, cj + 1)
    return (a + (b - a) * wx) * (1.0 - wy) + (d + (e - d) * wx) * wy


@dataclass(frozen=True, slots=True)
class NumpyShader:
    """The NumPy twin of GLSL_SHADING for one configuration."""

    cfg: ShadingConfig

    @property
    def sun(self) -> F64:
        return sun_direction_ned(self.cfg)

    def sky(self, rays_ned: F64) -> F64:
        """Sky colour of unit world rays (N, 3) -> (N, 3)."""
        c = self.cfg
        up = -rays_ned[:, 2]
        horizon, zenith, below = (
            np.array(rgb01(x)) for x in (c.sky_horizon_rgb, c.sky_zenith_rgb, c.below_horizon_rgb)
        )
        t = np.abs(up)[:, None] ** c.sky_exponent
        col = np.where(up[:, None] >= 0.0, horizon + (zenith - horizon) * t, horizon + (below - horizon) * t)
        glow = np.maximum(rays_ned @ self.sun, 0.0) ** c.sun_glow_exponent
        return col + c.sun_glow * glow[:, None]

    def ground_texture(self, north_m: F64, east_m: F64) -> F64:
        c = self.cfg
        fine = value_noise(north_m / c.ground_noise_fine_m, east_m / c.ground_noise_fine_m)
        coarse = value_noise(north_m / c.ground_noise_coarse_m, east_m / c.ground_noise_coarse_m)
        return (
            1.0
            + c.ground_noise_fine_amplitude * (2.0 * fine - 1.0)
            + c.ground_noise_coarse_amplitude * (2.0 * coarse - 1.0)
        )

    def object_texture(self, points_ned: F64) -> F64:
        c = self.cfg
        n, e, d = points_ned[:, 0], points_ned[:, 1], points_ned[:, 2]
        noise = value_noise((n + d) / c.object_noise_m, (e - d) / c.object_noise_m)
        return 1.0 + c.object_noise_amplitude * (2.0 * noise - 1.0)

    def shade(self, base: F64, normals: F64, visibility: F64, dist_m: F64) -> F64:
        """Lit and hazed surface colour; ``visibility`` is 1 in sunlight, 0 in shadow."""
        c = self.cfg
        lambert = np.maximum(normals @ self.sun, 0.0)
        hemi = c.ambient * (
            c.ambient_down_fraction + (1.0 - c.ambient_down_fraction) * (0.5 - 0.5 * normals[:, 2])
        )
        lit = 1.0 - c.shadow_darkening * (1.0 - visibility)
        col = base * (hemi + c.diffuse * lambert * lit)[:, None]
        s = np.clip((dist_m - c.fog_start_m) / (c.fog_end_m - c.fog_start_m), 0.0, 1.0)
        fog = c.fog_max * s * s * (3.0 - 2.0 * s)
        horizon = np.array(rgb01(c.sky_horizon_rgb))
        return col + (horizon - col) * fog[:, None]


def to_uint8(rgb01_image: F64) -> npt.NDArray[np.uint8]:
    return np.clip(np.rint(rgb01_image * 255.0), 0, 255).astype(np.uint8)
