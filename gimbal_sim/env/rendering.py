"""Pictures of a gimbal: off-screen frames through ``mujoco.Renderer``, or the passive viewer.

Off-screen rendering needs an OpenGL back end. mujoco chooses it when it is first
imported, from ``MUJOCO_GL`` (GLFW when unset on Linux), and that choice stands
except where it is GLFW with no display, which cannot open: there
:func:`make_renderer` draws through EGL, chosen when rendering starts, so that
``import gimbal_sim`` leaves the environment alone (set ``MUJOCO_GL=osmesa``
before the first ``import mujoco`` where EGL is missing). The shipped model's
``overview`` camera shows the carrier, both frames and the line of sight (a
red ray, a site of group 3, which the scene option here turns on).
"""

from __future__ import annotations

import inspect
import os
import sys

import mujoco
import numpy as np

CAMERA = "overview"
"""The MJCF camera frames are taken from."""

WIDTH, HEIGHT = 480, 360
"""Frame size (pixels) of :func:`make_renderer` by default."""

VIDEO_FPS = 50
"""Frames per second of a video: smooth enough for a 1 Hz sway, and a whole GIF delay
(20 ms)."""


def frame_interval(step_rate: float, fps: float = VIDEO_FPS) -> int:
    """Steps between video frames, k = round(``step_rate`` / ``fps``) ≥ 1: a frame every
    k-th step plays in real time at ``step_rate`` / k frames per second (``fps`` exactly
    when it divides the step rate)."""
    return max(1, round(step_rate / fps))


def has_display() -> bool:
    """Whether an on-screen window can open (the passive viewer needs one)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def scene_option() -> mujoco.MjvOption:
    """Default visual options plus the sites of group 3 (line of sight, IMU)."""
    option = mujoco.MjvOption()
    option.sitegroup[3] = 1
    return option


def make_renderer(
    model: mujoco.MjModel, width: int = WIDTH, height: int = HEIGHT
) -> mujoco.Renderer:
    """An off-screen renderer, or a RuntimeError saying which GL back end failed and why.

    Its GL context is mujoco's choice, except where that is GLFW on Linux with no
    display, which cannot open: there it is EGL (module docstring).
    """
    gl_context = inspect.getmodule(mujoco.Renderer).gl_context
    chosen = gl_context.GLContext
    headless = (
        sys.platform.startswith("linux")
        and not has_display()
        and getattr(chosen, "__module__", "").startswith("mujoco.glfw")
    )
    backend = "egl (GLFW needs a display)" if headless else repr(os.environ.get("MUJOCO_GL"))
    try:
        if not headless:
            return mujoco.Renderer(model, height, width)
        # mujoco.egl sets PYOPENGL_PLATFORM=egl when imported, as EGL needs
        from mujoco.egl import GLContext

        # mujoco.Renderer builds its context from its gl_context module's GLContext,
        # the class chosen at mujoco's import, read when a renderer is built: EGL's
        # stands in for it while this one is, and only then
        gl_context.GLContext = GLContext
        try:
            return mujoco.Renderer(model, height, width)
        finally:
            gl_context.GLContext = chosen
    except Exception as err:  # mujoco raises several kinds when no GL context loads
        raise RuntimeError(
            f"off-screen rendering needs an OpenGL back end; MUJOCO_GL = {backend} failed "
            f"({type(err).__name__}: {err}); try MUJOCO_GL=egl or MUJOCO_GL=osmesa"
        ) from err


def render_rgb(renderer, plant, index: int, camera: str = CAMERA) -> np.ndarray:
    """An RGB frame (H, W, 3) uint8 of gimbal ``index`` of ``plant``."""
    renderer.update_scene(plant.data[index], camera=camera, scene_option=scene_option())
    return renderer.render()


def sync_viewer(viewer, plant, index: int):
    """Show gimbal ``index`` in MuJoCo's passive viewer (opened on first use); returns it."""
    if viewer is None:
        import mujoco.viewer

        viewer = mujoco.viewer.launch_passive(plant.model, plant.data[index])
    viewer.sync()
    return viewer
