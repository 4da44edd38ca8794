"""moderngl backend: rasterisation on a headless EGL context (Mesa llvmpipe on CPU-only machines).

Passes per render call, all four views stacked vertically in one atlas per attachment:

* geometry: metric ray depth ``|p_world - camera|`` into an R32F colour attachment (not the depth
  buffer), the instance id into an R32I attachment, colour with a static sun shadow map;
* sky, where RGB is drawn (full-screen triangle at the far plane, drawn last with depth test
  LEQUAL, so it shades only the pixels no surface covered): sky colour, depth ``max_range_m`` and
  id 0. It writes every attachment, so no colour clear is relied on.
* without RGB there is no sky pass: the clear writes ``max_range_m`` into the ray-depth attachment
  (and the same float bits, garbage, into the id one), and after readback every pixel at
  ``max_range_m`` gets id 0, as the fragment shader gives a surface out of range. A full-screen sky
  pass cost about a fifteenth of a depth + ids set on llvmpipe.

When RGB and depth share a size one pass writes all three; otherwise a depth/id pass and a colour
pass run at their own sizes. Anti-aliasing is off (it would blend ids at edges). Per view, cull units
outside the frustum are skipped. All GL calls run on one dedicated thread that owns the context, so
``render`` may be called from any thread, and ``render_async`` hands a render to that thread itself.
"""

from __future__ import annotations

import ctypes
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import moderngl
import numpy as np
import numpy.typing as npt

from companion.types import CameraIntrinsics
from sim.render.base import F64, GLContextUnavailable, Renderer, ViewImages
from sim.render.camera import RigSpec, clip_from_relative, draw_ranges, frustum_visible, sun_direction_ned
from sim.render.config import RenderConfig
from sim.render.mesh import SceneMesh
from sim.render.shading import GLSL_SHADING, glsl_uniforms

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters


def keep_freed_memory() -> None:
    """Let glibc keep freed image buffers for the next frame instead of returning them to the kernel.

    Every render allocates its images afresh (the caller owns them). With glibc's defaults they are
    mmapped or trimmed on free, and the next frame faults them back in page by page: about a fifth
    of a depth render's time, measured on llvmpipe here. Process-wide; a no-op off glibc.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt(_M_MMAP_THRESHOLD, 32 << 20)  # glibc's largest (64-bit); larger images are mmapped
    mallopt(_M_TRIM_THRESHOLD, 256 << 20)


def create_gl_context() -> moderngl.Context:
    """The headless context factory (tests replace it to simulate a machine without EGL)."""
    # The stubs type ``backend`` wrongly (as a settings dict); the runtime takes the backend name.
    return moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]


_VERTEX = """
#version 330
uniform mat4 u_clip_from_rel;
uniform vec3 u_cam;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
in int in_inst;
out vec3 v_rel;
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_color;
flat out int v_inst;
void main() {
    v_rel = in_pos - u_cam;
    v_pos = in_pos;
    v_normal = in_normal;
    v_color = in_color;
    v_inst = in_inst;
    gl_Position = u_clip_from_rel * vec4(v_rel, 1.0);
}
"""

_FRAGMENT = """
in vec3 v_rel;
in vec3 v_pos;
in vec3 v_normal;
in vec3 v_color;
flat in int v_inst;
uniform vec2 u_terrain_origin;
uniform float u_terrain_cell;
uniform ivec2 u_terrain_cells;

uniform float u_terrain_edge_sharpness;

// Texture coordinate whose linear filtering blends neighbouring cells only near their border.
vec2 terrain_uv() {
    vec2 p = ((v_pos.xy - u_terrain_origin) / u_terrain_cell).yx - 0.5;
    vec2 i = floor(p);
    vec2 f = clamp((p - i - 0.5) * u_terrain_edge_sharpness + 0.5, 0.0, 1.0);
    return (i + f + 0.5) / vec2(u_terrain_cells.yx);
}

ivec2 terrain_texel() {
    ivec2 ij = ivec2(floor((v_pos.xy - u_terrain_origin) / u_terrain_cell));
    ij = clamp(ij, ivec2(0), u_terrain_cells - 1);
    return ij.yx;
}

#ifdef GEOM
uniform isampler2D u_terrain_ids;
uniform float u_max_range;
layout(location = LOC_DEPTH) out float o_depth;
layout(location = LOC_ID) out int o_id;
#endif
#ifdef COLOR
uniform sampler2D u_terrain_colors;
uniform sampler2DShadow u_shadow_map;
uniform mat4 u_shadow_from_world;
uniform float u_shadow_bias;
uniform float u_shadow_offset_m;
layout(location = 0) out vec4 o_color;

float sun_visibility(vec3 n) {
    vec3 s = (u_shadow_from_world * vec4(v_pos + n * u_shadow_offset_m, 1.0)).xyz * 0.5 + 0.5;
    if (any(lessThan(s, vec3(0.0))) || any(greaterThan(s, vec3(1.0)))) return 1.0;
    return texture(u_shadow_map, vec3(s.xy, s.z - u_shadow_bias));
}
#endif

void main() {
    float dist = length(v_rel);
#ifdef GEOM
#ifdef TERRAIN
    int id = texelFetch(u_terrain_ids, terrain_texel(), 0).r;
#else
    int id = v_inst;
#endif
    bool in_range = dist < u_max_range;
    o_depth = in_range ? dist : u_max_range;
    o_id = in_range ? id : 0;
#endif
#ifdef COLOR
    vec3 n = normalize(v_normal);
    if (dot(n, v_rel) > 0.0) n = -n;
#ifdef TERRAIN
    vec3 base = texture(u_terrain_colors, terrain_uv()).rgb * ground_texture(v_pos.xy);
#else
    vec3 base = v_color * object_texture(v_pos);
#endif
    o_color = vec4(clamp(shade(base, n, sun_visibility(n), dist), 0.0, 1.0), 1.0);
#endif
}
"""

_SKY_VERTEX = """
#version 330
void main() {
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(p, 1.0, 1.0);
}
"""

_SKY_FRAGMENT = """
uniform mat3 u_world_from_optical;
uniform vec4 u_intrinsics;
uniform float u_viewport_y;
#ifdef GEOM
uniform float u_max_range;
layout(location = LOC_DEPTH) out float o_depth;
layout(location = LOC_ID) out int o_id;
#endif
#ifdef COLOR
layout(location = 0) out vec4 o_color;
#endif
void main() {
#ifdef GEOM
    o_depth = u_max_range;
    o_id = 0;
#endif
#ifdef COLOR
    vec2 px = vec2(gl_FragCoord.x, gl_FragCoord.y - u_viewport_y);
    vec3 ray = u_world_from_optical * vec3((px - u_intrinsics.zw) / u_intrinsics.xy, 1.0);
    o_color = vec4(clamp(sky_color(normalize(ray)), 0.0, 1.0), 1.0);
#endif
}
"""

_SHADOW_VERTEX = """
#version 330
uniform mat4 u_shadow_from_world;
in vec3 in_pos;
void main() { gl_Position = u_shadow_from_world * vec4(in_pos, 1.0); }
"""

_SHADOW_FRAGMENT = """
#version 330
void main() {}
"""


def _fragment_source(body: str, geom: bool, color: bool, terrain: bool = False) -> str:
    defines = ["#version 330"]
    if terrain:
        defines.append("#define TERRAIN")
    if geom:
        defines += ["#define GEOM", f"#define LOC_DEPTH {int(color)}", f"#define LOC_ID {int(color) + 1}"]
    if color:
        defines += ["#define COLOR", "#define SURFACE"]
    return "\n".join(defines) + GLSL_SHADING + body


def _uniform(prog: moderngl.Program, name: str) -> moderngl.Uniform | None:
    """The uniform ``name`` if the compiled program kept it (the compiler drops unused ones)."""
    member = prog.get(name, None)
    return member if isinstance(member, moderngl.Uniform) else None


def _set_uniforms(prog: moderngl.Program, values: dict[str, Any]) -> None:
    for name, value in values.items():
        uniform = _uniform(prog, name)
        if uniform is not None:
            uniform.value = value


def _write(prog: moderngl.Program, name: str, data: bytes) -> None:
    uniform = _uniform(prog, name)
    if uniform is not None:
        uniform.write(data)


def _mat(m: F64) -> bytes:
    """A 4x4 or 3x3 matrix as GLSL wants it (column-major float32)."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


def shadow_matrix(mesh: SceneMesh, sun_ned: F64) -> tuple[F64, float]:
    """Orthographic sun-view clip matrix covering all geometry, and its depth span in metres."""
    forward = -sun_ned
    helper = np.array([1.0, 0.0, 0.0]) if abs(forward[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    right = np.cross(helper, forward)
    right /= np.linalg.norm(right)
    up = np.cross(forward, right)
    rot = np.stack([right, up, forward])
    lo, hi = mesh.bounds_ned
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    light = corners @ rot.T
    lmin, lmax = light.min(axis=0), light.max(axis=0)
    span = np.maximum(lmax - lmin, 1e-3)
    scale = np.diag(np.append(2.0 / span, 1.0))
    scale[:3, 3] = -(lmin + lmax) / span
    view = np.eye(4)
    view[:3, :3] = rot
    return scale @ view, float(span[2])


@dataclass
class _Surface:
    """A program and its vertex array: one kind of surface (terrain or objects), or the sky."""

    program: moderngl.Program
    vao: moderngl.VertexArray

    def release(self) -> None:
        self.vao.release()
        self.program.release()


@dataclass
class _Target:
    """Framebuffer of one pass: the four views stacked vertically."""

    k: CameraIntrinsics
    fbo: moderngl.Framebuffer
    textures: list[moderngl.Texture]
    depth_buffer: moderngl.Renderbuffer
    geom: bool
    color: bool
    terrain: _Surface
    objects: _Surface
    sky: _Surface | None
    """Only where colour is drawn (see the module docstring)."""

    def release(self) -> None:
        self.terrain.release()
        self.objects.release()
        if self.sky is not None:
            self.sky.release()
        self.fbo.release()
        self.depth_buffer.release()
        for tex in self.textures:
            tex.release()


class ModernGLRenderer(Renderer):
    backend_name = "moderngl"

    def __init__(self, mesh: SceneMesh, rig: RigSpec, config: RenderConfig):
        super().__init__(mesh, rig, config)
        self._executor: ThreadPoolExecutor | None = ThreadPoolExecutor(1, thread_name_prefix="sim-render-gl")
        try:
            self._executor.submit(self._setup).result()
        except BaseException:
            self._executor.shutdown(wait=True)
            self._executor = None
            raise

    @property
    def device(self) -> str:
        """The OpenGL implementation in use, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"."""
        return self._device

    # -- set-up (GL thread) ------------------------------------------------------------------------------

    def _setup(self) -> None:
        keep_freed_memory()
        if self.config.lp_num_threads > 0:
            os.environ.setdefault("LP_NUM_THREADS", str(self.config.lp_num_threads))
        try:
            self._ctx = create_gl_context()
        except Exception as err:
            raise GLContextUnavailable(f"{type(err).__name__}: {err}") from err
        ctx, mesh = self._ctx, self.mesh
        self._device = str(ctx.info["GL_RENDERER"])
        self._index_buffer = ctx.buffer(mesh.triangles.tobytes())
        self._buffers = [
            ctx.buffer(mesh.vertices_ned.tobytes()),
            ctx.buffer(mesh.normals_ned.tobytes()),
            ctx.buffer(mesh.colors_rgb.tobytes()),
            ctx.buffer(mesh.instance_ids.tobytes()),
        ]
        grid = mesh.terrain.grid
        size = (grid.cols, grid.rows)
        self._terrain_ids = ctx.texture(size, 1, mesh.terrain.instance_ids.tobytes(), dtype="i4")
        self._terrain_colors = ctx.texture(size, 3, mesh.terrain.colors_rgb.tobytes(), alignment=1)
        for tex in (self._terrain_ids, self._terrain_colors):
            tex.repeat_x = tex.repeat_y = False
        self._terrain_ids.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._terrain_colors.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._uniforms: dict[str, Any] = {
            **glsl_uniforms(self.config.shading),
            "u_terrain_origin": (grid.origin_north_m, grid.origin_east_m),
            "u_terrain_cell": grid.resolution_m,
            "u_terrain_cells": (grid.rows, grid.cols),
            "u_terrain_edge_sharpness": self.config.shading.terrain_edge_sharpness,
            "u_max_range": self.rig.max_range_m,
            "u_terrain_ids": 0,
            "u_terrain_colors": 1,
            "u_shadow_map": 2,
        }
        self._shadow_tex: moderngl.Texture | None = None
        if self.rig.rgb is None:
            self._targets = [self._make_target(self.rig.depth, geom=True, color=False)]
            return
        self._shadow_tex = self._render_shadow_map()
        if self.rig.shared_size:
            self._targets = [self._make_target(self.rig.depth, geom=True, color=True)]
        else:
            self._targets = [
                self._make_target(self.rig.depth, geom=True, color=False),
                self._make_target(self.rig.rgb, geom=False, color=True),
            ]

    def _render_shadow_map(self) -> moderngl.Texture:
        """Depth of all geometry seen from the sun (static scene and sun: rendered once)."""
        ctx, shading = self._ctx, self.config.shading
        n = shading.shadow_map_size
        matrix, depth_span_m = shadow_matrix(self.mesh, sun_direction_ned(shading))
        tex = ctx.depth_texture((n, n))
        tex.compare_func = "<="
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        prog = ctx.program(vertex_shader=_SHADOW_VERTEX, fragment_shader=_SHADOW_FRAGMENT)
        _write(prog, "u_shadow_from_world", _mat(matrix))
        vao = ctx.vertex_array(
            prog, [(self._buffers[0], "3f", "in_pos")], index_buffer=self._index_buffer, index_element_size=4
        )
        fbo = ctx.framebuffer(depth_attachment=tex)
        fbo.use()
        fbo.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        vao.render(moderngl.TRIANGLES)
        ctx.finish()
        vao.release()
        prog.release()
        fbo.release()
        self._shadow_matrix = _mat(matrix)
        # Depth in the map spans [0, 1] over depth_span_m metres.
        self._uniforms["u_shadow_bias"] = shading.shadow_bias_m / depth_span_m
        self._uniforms["u_shadow_offset_m"] = shading.shadow_normal_offset_m
        return tex

    def _make_target(self, k: CameraIntrinsics, geom: bool, color: bool) -> _Target:
        ctx = self._ctx
        size = (k.width, len(self.rig.mounts) * k.height)
        textures = []
        if color:
            textures.append(ctx.texture(size, 4))
        if geom:
            textures += [ctx.texture(size, 1, dtype="f4"), ctx.texture(size, 1, dtype="i4")]
        for tex in textures:
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        depth_buffer = ctx.depth_renderbuffer(size)
        fbo = ctx.framebuffer(color_attachments=textures, depth_attachment=depth_buffer)
        sky = None
        if color:
            sky_program = ctx.program(
                vertex_shader=_SKY_VERTEX, fragment_shader=_fragment_source(_SKY_FRAGMENT, geom, color)
            )
            _set_uniforms(sky_program, self._uniforms)
            sky = _Surface(sky_program, ctx.vertex_array(sky_program, []))
        terrain, objects = (self._make_surface(geom, color, terrain) for terrain in (True, False))
        return _Target(k, fbo, textures, depth_buffer, geom, color, terrain, objects, sky)

    def _make_surface(self, geom: bool, color: bool, terrain: bool) -> _Surface:
        """A program of its own per surface kind: a fragment then computes only its kind's id and
        colour (a branch on the vertex's kind would run both sides on mixed pixel blocks)."""
        ctx = self._ctx
        program = ctx.program(
            vertex_shader=_VERTEX, fragment_shader=_fragment_source(_FRAGMENT, geom, color, terrain)
        )
        _set_uniforms(program, self._uniforms)
        if color:
            _write(program, "u_shadow_from_world", self._shadow_matrix)
        layout = [
            (self._buffers[0], "3f", "in_pos"),
            (self._buffers[1], "3f", "in_normal"),
            (self._buffers[2], "3f1", "in_color"),
            (self._buffers[3], "i", "in_inst"),
        ]
        used = [entry for entry in layout if program.get(entry[2], None) is not None]
        vao = ctx.vertex_array(program, used, index_buffer=self._index_buffer, index_element_size=4)
        return _Surface(program, vao)

    # -- rendering (GL thread) ---------------------------------------------------------------------------

    def _render_executor(self) -> ThreadPoolExecutor:
        if self._executor is None:
            raise RuntimeError("renderer is closed")
        return self._executor

    def _render_views(self, tfs: list[F64]) -> list[ViewImages]:
        self._terrain_ids.use(0)
        self._terrain_colors.use(1)
        if self._shadow_tex is not None:
            self._shadow_tex.use(2)
        rgb: list[npt.NDArray[np.uint8] | None] = [None] * len(tfs)
        depth: list[npt.NDArray[np.float32]] = []
        ids: list[npt.NDArray[np.int32]] = []
        for target in self._targets:
            self._draw(target, tfs)
            k, n = target.k, len(tfs)
            if target.color:
                colors = np.empty((n, k.height, k.width, 3), np.uint8)
                target.fbo.read_into(
                    colors, viewport=(0, 0, k.width, n * k.height), components=3, alignment=1
                )
                rgb = list(colors)
            if target.geom:
                d = np.empty((n, k.height, k.width), np.float32)
                i = np.empty((n, k.height, k.width), np.int32)
                target.textures[-2].read_into(d)
                target.textures[-1].read_into(i)
                if target.sky is None:  # the pixels no surface covered hold the clear (see _draw)
                    np.copyto(i, 0, where=d == np.float32(self.rig.max_range_m))
                depth, ids = list(d), list(i)
        return [ViewImages(c, d, i) for c, d, i in zip(rgb, depth, ids, strict=True)]

    def _draw(self, target: _Target, tfs: list[F64]) -> None:
        ctx, cfg, k = self._ctx, self.config, target.k
        far_m = cfg.color_far_m if target.color else self.rig.max_range_m
        target.fbo.use()
        target.fbo.viewport = (0, 0, k.width, len(tfs) * k.height)
        # With a sky pass every pixel of every attachment is written by geometry or sky; without,
        # the ray depth of the pixels no surface covers is this clear (ids: see _render_views).
        target.fbo.clear(red=0.0 if target.sky is not None else self.rig.max_range_m, depth=1.0)
        # Every triangle faces its outward normal (sim.render.mesh), so back faces are never seen.
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.disable(moderngl.BLEND)
        ctx.front_face, ctx.cull_face = "ccw", "back"
        mesh = self.mesh
        split = mesh.terrain_units
        # Objects first: the depth test then rejects the terrain behind them before it is shaded (a
        # tenth of a depth set on llvmpipe). Where the two meet at exactly equal depth the object wins.
        kinds = ((target.objects, slice(split, None)), (target.terrain, slice(0, split)))
        visible_all = frustum_visible(
            np.stack(tfs), k, cfg.near_m, far_m, mesh.unit_center_ned, mesh.unit_radius_m
        )
        for view, (tf, visible) in enumerate(zip(tfs, visible_all, strict=True)):
            y0 = view * k.height
            target.fbo.viewport = (0, y0, k.width, k.height)
            ctx.depth_func = "<"
            clip = _mat(clip_from_relative(tf, k, cfg.near_m, far_m))
            cam = tuple(float(x) for x in tf[:3, 3])
            for surface, units in kinds:
                first, count = mesh.unit_first[units], mesh.unit_count[units]
                ranges = draw_ranges(visible[units], first, count, cfg.cull_merge_gap_triangles)
                if not ranges:
                    continue
                _write(surface.program, "u_clip_from_rel", clip)
                _set_uniforms(surface.program, {"u_cam": cam})
                for first_triangle, triangles in ranges:
                    surface.vao.render(moderngl.TRIANGLES, vertices=3 * triangles, first=3 * first_triangle)
            if target.sky is None:
                continue
            # The sky last, at the far plane: the depth test leaves it only the pixels no surface took.
            _write(target.sky.program, "u_world_from_optical", _mat(tf[:3, :3]))
            _set_uniforms(
                target.sky.program, {"u_intrinsics": (k.fx, k.fy, k.cx, k.cy), "u_viewport_y": float(y0)}
            )
            ctx.depth_func = "<="
            target.sky.vao.render(moderngl.TRIANGLES, vertices=3)

    # -- teardown ----------------------------------------------------------------------------------------

    def _close_backend(self) -> None:
        executor, self._executor = self._executor, None
        if executor is None:
            return
        executor.submit(self._release).result()
        executor.shutdown(wait=True)

    def _release(self) -> None:
        for target in self._targets:
            target.release()
        for buffer in (*self._buffers, self._index_buffer):
            buffer.release()
        for tex in (self._terrain_ids, self._terrain_colors):
            tex.release()
        if self._shadow_tex is not None:
            self._shadow_tex.release()
        self._ctx.release()
