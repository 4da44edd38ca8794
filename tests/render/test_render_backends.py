"""Backend agreement and selection, the camera rig, the benchmark and the sample frames."""

from __future__ import annotations

import asyncio
import logging
import os
import threading
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from render_analytic import TinyScene, flat_terrain, frame_rays, ray_plane_up

import sim.render.gl_backend as gl_backend
from companion.perception.base import CameraRig
from companion.types import Pose, ViewSet
from sim.render import GLContextUnavailable, RenderConfig, SimCameraRig, benchmark_render, make_renderer
from sim.render.base import Renderer, ViewImages
from sim.render.demo import demo_scene, write_sample_frames

pytestmark = pytest.mark.render

DEMO = demo_scene(half_extent_m=60.0, cell_m=2.0)
POSES = (Pose(-6.0, 1.5, -6.0, 0.0), Pose(-30.0, -20.0, -25.0, 60.0), Pose(15.0, 10.0, -3.0, -150.0))


def _no_egl() -> None:
    raise RuntimeError("eglInitialize failed (0x3001)")


@pytest.mark.usefixtures("need_egl")
def test_backends_agree_on_depth_ids_and_roughly_on_colour() -> None:
    size = (128, 96)
    with (
        make_renderer(DEMO, "moderngl", rgb_size=size, depth_size=size) as gl,
        make_renderer(DEMO, "embree", rgb_size=size, depth_size=size) as ray,
    ):
        for pose in POSES:
            a, b = gl.render(pose), ray.render(pose)
            for name in a.frames:
                fa, fb = a[name], b[name]
                assert fa.instance_id is not None and fb.instance_id is not None
                same = fa.instance_id == fb.instance_id
                assert same.mean() >= 0.99, (pose, name, same.mean())
                close = np.abs(fa.depth_m - fb.depth_m)[same] <= 0.01
                assert close.mean() >= 0.995, (pose, name, close.mean())
                diff = np.abs(fa.rgb.astype(int) - fb.rgb.astype(int))
                assert fa.rgb.shape == (96, 128, 3) and np.median(diff) <= 3, (pose, name)


def test_fallback_to_embree_logs_one_line(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(gl_backend, "create_gl_context", _no_egl)
    with caplog.at_level(logging.DEBUG, logger="sim.render"):
        renderer = make_renderer(TinyScene(flat_terrain(), ()), rgb_size=None, depth_size=(16, 16))
    with renderer:
        assert renderer.backend_name == "embree"
        assert renderer.render(Pose(0.0, 0.0, -5.0, 0.0))["down"].depth_m.shape == (16, 16)
    records = [r for r in caplog.records if r.name == "sim.render"]
    assert len(records) == 1
    assert "embree" in records[0].getMessage() and "eglInitialize failed" in records[0].getMessage()
    assert records[0].levelno == logging.WARNING


def test_explicit_moderngl_without_egl_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(gl_backend, "create_gl_context", _no_egl)
    with pytest.raises(GLContextUnavailable, match="libegl1"):
        make_renderer(TinyScene(flat_terrain(), ()), "moderngl", rgb_size=None, depth_size=(16, 16))


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(ValueError, match="allowed"):
        make_renderer(TinyScene(flat_terrain(), ()), "vulkan")


@pytest.mark.usefixtures("need_egl")
def test_auto_picks_moderngl_logs_one_line_and_sets_lp_num_threads(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    with (
        caplog.at_level(logging.DEBUG, logger="sim.render"),
        make_renderer(TinyScene(flat_terrain(), ()), rgb_size=None, depth_size=(16, 16)) as renderer,
    ):
        assert renderer.backend_name == "moderngl"
        assert os.environ["LP_NUM_THREADS"] == "1"
    records = [r for r in caplog.records if r.name == "sim.render"]
    assert len(records) == 1 and "moderngl" in records[0].getMessage()
    monkeypatch.setenv("LP_NUM_THREADS", "2")
    make_renderer(TinyScene(flat_terrain(), ()), "moderngl", rgb_size=None, depth_size=(8, 8)).close()
    assert os.environ["LP_NUM_THREADS"] == "2"


def test_rgb_sizes_and_the_depth_only_rig(backend: str) -> None:
    scene = TinyScene(flat_terrain(up_m=1.0), ())
    pose = Pose(0.0, 0.0, -8.0, 20.0)
    with make_renderer(scene, backend, rgb_size=None, depth_size=(40, 30)) as renderer:
        frame = renderer.render(pose)["front"]
    assert frame.rgb.shape == (0, 0, 3) and frame.rgb.dtype == np.uint8
    assert frame.rgb_intrinsics == frame.depth_intrinsics
    assert (
        frame.depth_m.shape == (30, 40)
        and frame.instance_id is not None
        and frame.instance_id.shape == (30, 40)
    )
    origin, dirs = frame_rays(frame)
    t = ray_plane_up(origin, dirs, 1.0)
    ground = t < 99.0
    assert ground.sum() > 300 and np.median(np.abs(frame.depth_m - t)[ground]) <= 0.01
    with make_renderer(scene, backend, rgb_size=(64, 48), depth_size=(40, 30)) as renderer:
        views = renderer.render(pose)
    front = views["front"]
    assert front.rgb.shape == (48, 64, 3) and front.rgb_intrinsics.width == 64
    sky_row, ground_row = front.rgb[2].astype(int), front.rgb[-3].astype(int)
    assert sky_row[:, 2].mean() > sky_row[:, 0].mean(), "sky is blue at the top"
    assert abs(ground_row.mean() - 100) < 60, "ground keeps its grey terrain colour"
    down = views["down"]
    assert down.rgb.shape == (48, 64, 3) and np.all(down.depth_m < 100.0)


def test_render_after_close_is_refused(backend: str) -> None:
    renderer = make_renderer(TinyScene(flat_terrain(), ()), backend, rgb_size=None, depth_size=(8, 8))
    renderer.close()
    renderer.close()
    with pytest.raises(RuntimeError, match="closed"):
        renderer.render(Pose(0.0, 0.0, -5.0, 0.0))


def test_camera_rig_renders_off_the_event_loop(backend: str) -> None:
    renderer = make_renderer(DEMO, backend, rgb_size=(96, 96), depth_size=(96, 96))
    sim_rig = SimCameraRig(renderer, clock_us=lambda: 42)
    rig: CameraRig = sim_rig  # the decision stack sees only the interface

    async def main() -> tuple[int, ViewSet]:
        ticks = 0
        done = asyncio.Event()

        async def ticker() -> None:
            nonlocal ticks
            while not done.is_set():
                ticks += 1
                await asyncio.sleep(0)

        async with asyncio.TaskGroup() as tg:
            tg.create_task(ticker())
            views = await rig.capture(POSES[0])
            done.set()
        return ticks, views

    try:
        ticks, views = asyncio.run(main())
    finally:
        sim_rig.close()
    assert ticks > 3, "the event loop kept running while the views rendered"
    assert set(views.frames) == {"front", "left", "right", "down"}
    assert views.timestamp_us == 42 and views.pose == POSES[0]
    assert all(f.timestamp_us == 42 for f in views.frames.values())


def test_camera_rig_hands_only_new_renders_off_the_event_loop(backend: str) -> None:
    """Kept images come back on the event loop; a render takes one hand-off, to the backend's own
    thread where it has one (moderngl's GL thread)."""
    clock = iter(range(1, 10))
    renderer = make_renderer(
        DEMO, backend, rgb_size=None, depth_size=(24, 24), config=RenderConfig(view_cache_sets=2)
    )
    render_threads: list[str] = []
    inner = renderer._render_views

    def noted(tfs: list[npt.NDArray[np.float64]]) -> list[ViewImages]:
        render_threads.append(threading.current_thread().name)
        return inner(tfs)

    renderer._render_views = noted  # type: ignore[method-assign]
    rig = SimCameraRig(renderer, lambda: next(clock))

    async def main() -> tuple[ViewSet, ViewSet, list[Any]]:
        loop = asyncio.get_running_loop()
        handed_off: list[Any] = []
        run_in_executor = loop.run_in_executor

        def counted(executor: Any, fn: Any, *args: Any) -> Any:
            handed_off.append(fn)
            return run_in_executor(executor, fn, *args)

        loop.run_in_executor = counted  # type: ignore[method-assign]
        first = await rig.capture(POSES[0])
        again = await rig.capture(POSES[0])
        await rig.capture(POSES[1])
        return first, again, handed_off

    try:
        first, again, handed_off = asyncio.run(main())
    finally:
        rig.close()
    assert len(handed_off) == 2 and len(render_threads) == 2  # the first and third captures rendered
    assert again["down"].depth_m is first["down"].depth_m and again.timestamp_us == 2
    assert threading.main_thread().name not in render_threads
    if backend == "moderngl":
        assert all(name.startswith("sim-render-gl") for name in render_threads)


def test_benchmark_reports_sets_per_second(monkeypatch: pytest.MonkeyPatch) -> None:
    result = benchmark_render(DEMO, backends=("embree",), sizes=((24, 24), (32, 16)), seconds=0.05)
    assert set(result) == {"embree"} and set(result["embree"]) == {"device", "24x24", "32x16"}
    for size in ("24x24", "32x16"):
        runs = result["embree"][size]
        assert set(runs) == {"rgb+depth+ids", "depth+ids"}
        assert all(v["sets_per_s"] > 0 and v["sets"] >= 1 for v in runs.values())
    depth_only = benchmark_render(
        DEMO, backends=("embree",), sizes=((24, 24),), seconds=0.05, passes=("depth+ids",)
    )
    assert set(depth_only["embree"]["24x24"]) == {"depth+ids"}
    with pytest.raises(ValueError, match="unknown render passes"):
        benchmark_render(DEMO, backends=("embree",), passes=("depth",))
    monkeypatch.setattr(gl_backend, "create_gl_context", _no_egl)
    missing = benchmark_render(DEMO, backends=("moderngl",), sizes=((24, 24),), seconds=0.05)
    assert "eglInitialize failed" in missing["moderngl"]["error"]


def test_sample_frames_are_written(tmp_path: object) -> None:
    paths = write_sample_frames(DEMO, tmp_path, "embree", size=(40, 32))  # type: ignore[arg-type]
    assert len(paths) == 6
    for path in paths:
        img = cv2.imread(str(path))
        assert img is not None and img.shape == (32, 40, 3)


def _count_renders(renderer: Renderer) -> list[int]:
    """Replace ``renderer``'s backend render by one that also notes each call."""
    calls: list[int] = []
    inner = renderer._render_views

    def counted(tfs: list[npt.NDArray[np.float64]]) -> list[ViewImages]:
        calls.append(len(tfs))
        return inner(tfs)

    renderer._render_views = counted  # type: ignore[method-assign]
    return calls


def test_a_pose_met_again_gives_the_kept_images_with_the_new_timestamp(backend: str) -> None:
    assert RenderConfig().view_cache_sets == 0  # kept only where poses are met again exactly
    size = (48, 32)
    config = RenderConfig(view_cache_sets=2)
    uncached = config.model_copy(update={"view_cache_sets": 0})
    with (
        make_renderer(DEMO, backend, rgb_size=size, depth_size=size, config=config) as renderer,
        make_renderer(DEMO, backend, rgb_size=size, depth_size=size, config=uncached) as fresh,
    ):
        rendered, fresh_rendered = _count_renders(renderer), _count_renders(fresh)
        first = renderer.render(POSES[0], timestamp_us=1)
        again = renderer.render(POSES[0], timestamp_us=2)
        assert len(rendered) == 1
        want = fresh.render(POSES[0], timestamp_us=2)
        for name, frame in again.frames.items():
            assert frame.timestamp_us == 2 and first[name].timestamp_us == 1
            assert frame.depth_m is first[name].depth_m and frame.instance_id is first[name].instance_id
            # The same bits as a render of that pose.
            assert np.array_equal(frame.rgb, want[name].rgb)
            assert np.array_equal(frame.depth_m, want[name].depth_m)
            assert np.array_equal(frame.instance_id, want[name].instance_id)
            with pytest.raises(ValueError, match="read-only"):
                frame.depth_m[0, 0] = 0.0  # later frames share the arrays
        # Two sets are kept, the least recently met goes first.
        renderer.render(POSES[1])
        renderer.render(POSES[0])
        renderer.render(POSES[2])  # drops POSES[1]
        assert len(rendered) == 3
        renderer.render(POSES[0])
        renderer.render(POSES[1])
        assert len(rendered) == 4
        # Without the cache every render renders.
        fresh.render(POSES[0])
        assert len(fresh_rendered) == 2
        # The event loop's path keeps and finds the same images.
        kept = asyncio.run(renderer.render_async(POSES[0], timestamp_us=5))
        assert kept["front"].timestamp_us == 5 and kept["front"].depth_m is first["front"].depth_m
        assert len(rendered) == 4
        asyncio.run(fresh.render_async(POSES[0]))
        assert len(fresh_rendered) == 3
    with pytest.raises(RuntimeError, match="closed"):
        renderer.render(POSES[0])  # a closed renderer keeps nothing
