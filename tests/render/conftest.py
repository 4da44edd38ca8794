from __future__ import annotations

import functools

import pytest


@functools.cache
def egl_problem() -> str | None:
    """Why no headless EGL context can be made here, or None when it can."""
    try:
        from sim.render.gl_backend import create_gl_context

        create_gl_context().release()
    except Exception as err:
        return f"{type(err).__name__}: {err}"
    return None


@pytest.fixture(params=["moderngl", "embree"])
def backend(request: pytest.FixtureRequest) -> str:
    if request.param == "moderngl" and egl_problem():
        pytest.skip(f"no EGL context: {egl_problem()}")
    return str(request.param)


@pytest.fixture
def need_egl() -> None:
    if egl_problem():
        pytest.skip(f"no EGL context: {egl_problem()}")
