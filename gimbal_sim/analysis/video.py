"""Videos of one episode of a :class:`~gimbal_sim.env.GimbalEnv`, as MP4 or GIF.

Writing needs the ``video`` extra (``pip install "gimbal-sim[video]"``):
imageio, and imageio-ffmpeg for MP4 (it ships its own ffmpeg: a 68 MB download,
173 MB installed).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from gimbal_sim.env.rendering import VIDEO_FPS, frame_interval
from gimbal_sim.validation import SpecError, require_positive

FORMATS = {".mp4": ("imageio", "imageio_ffmpeg"), ".gif": ("imageio",)}
"""Suffix → the modules its writer needs."""

DEFAULT_FPS = VIDEO_FPS

Policy = Callable[[np.ndarray], Any]


def check_video_path(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path, once its suffix names a format and that format's writer imports.

    Raises
    ------
    SpecError
        The suffix is neither ``.mp4`` nor ``.gif``.
    ImportError
        imageio (or, for MP4, imageio-ffmpeg) is not installed.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise SpecError(
            f"video path = {str(path)!r} has suffix {path.suffix!r}; allowed: {', '.join(FORMATS)}"
        )
    for module in FORMATS[suffix]:
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise ImportError(
                f"writing a {suffix} video needs {module}, which is not installed; "
                'install it with pip install "gimbal-sim[video]"'
            ) from err
    return path


def record(
    env: str | gym.Env,
    policy: Policy | None = None,
    seconds: float | None = None,
    path: str | os.PathLike[str] = "episode.mp4",
    fps: int = DEFAULT_FPS,
    seed: int | None = None,
    *,
    overlay: bool = True,
    progress: bool = True,
) -> Path:
    """Run one episode and write it as a video that plays in real time.

    The environment steps at its control rate (1 kHz by default), far above
    any display's, so only every k-th step is rendered, k = control rate /
    ``fps`` (20 at 1 kHz and 50 fps): frame i shows the gimbal at t = i/``fps``
    and the video lasts ``seconds``, ``seconds`` × ``fps`` frames. The episode
    stops early if the environment terminates or truncates it.

    Parameters
    ----------
    env : str or gymnasium.Env
        An environment id (``"gimbal_sim/Sway-v0"``), built here with
        ``render_mode="rgb_array"`` and closed at the end, or an environment
        made with that render mode (left open).
    policy : callable, optional
        Observation → action. None: the zero action, which in the default
        rate mode runs the scenario's own controller and command as they are.
    seconds : float, optional
        Simulated (and video) duration; default the scenario's ``duration``.
    path : str or PathLike
        ``.mp4`` (H.264 through imageio-ffmpeg) or ``.gif`` (through Pillow,
        which holds every frame in memory until the end: keep GIFs short).
    fps : int
        Frames per second; must divide the control rate. A GIF stores whole
        hundredths of a second per frame, so for GIFs use 50, 25, 20 or 10.
    seed : int, optional
        Passed to ``env.reset``.
    overlay : bool
        Write the time and the line-of-sight rate error in the frame's corner.
    progress : bool
        Show a progress bar (on stderr, and only when it is a terminal).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SpecError
        Unknown suffix, an environment that does not render ``rgb_array``, or
        an ``fps`` that does not divide the control rate.
    ImportError
        The ``video`` extra is missing.
    """
    path = check_video_path(path)
    owned = isinstance(env, str)
    if owned:
        env = gym.make(env, render_mode="rgb_array")
    try:
        if env.render_mode != "rgb_array":
            raise SpecError(
                f"env.render_mode = {env.render_mode!r}; record needs an environment made "
                'with render_mode="rgb_array"'
            )
        steps, every = _schedule(env, seconds, fps)
        act = policy or _zero_action(env.action_space)
        obs, info = env.reset(seed=seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        with _writer(path, fps) as writer:
            _write_episode(env, act, obs, info, writer, steps, every, overlay, progress)
    finally:
        if owned:
            env.close()
    return path


def _write_episode(
    env: gym.Env,
    act: Policy,
    obs: Any,
    info: dict[str, Any],
    writer: Any,
    steps: int,
    every: int,
    overlay: bool,
    progress: bool,
) -> None:
    """Step the reset ``env`` up to ``steps`` times under ``act``, a frame to ``writer``
    every ``every`` steps (before the step, so frame i is at t = i·every·dt)."""
    with tqdm(
        total=steps, disable=not progress or None, unit="step", desc="recording", leave=False
    ) as bar:
        for k in range(steps):
            if k % every == 0:
                frame = env.render()
                writer.append_data(_annotate(frame, info) if overlay else frame)
            obs, _, terminated, truncated, info = env.step(act(obs))
            bar.update()
            if terminated or truncated:
                break


def _writer(path: Path, fps: int):
    """An imageio writer for ``path``'s format at ``fps``."""
    import imageio.v2 as imageio

    if path.suffix.lower() == ".mp4":
        # H.264 in yuv420p needs even sides only; imageio's default block of 16
        # would rescale a 480 × 360 frame.
        return imageio.get_writer(
            path, format="FFMPEG", fps=fps, macro_block_size=2, ffmpeg_log_level="error"
        )
    return imageio.get_writer(path, mode="I", duration=1000 / fps, loop=0)


def _schedule(env: gym.Env, seconds: float | None, fps: int) -> tuple[int, int]:
    """The steps of a ``seconds`` (default: the scenario's duration) long recording of
    ``env``, and the steps between its frames at ``fps``."""
    control_rate = 1.0 / env.unwrapped.dt
    every = _steps_per_frame(control_rate, fps)
    if seconds is None:
        seconds = env.unwrapped.scenario.duration
    require_positive("seconds", seconds)
    return round(seconds * control_rate), every


def _steps_per_frame(control_rate: float, fps: int) -> int:
    """Control steps between frames, refusing an ``fps`` that would not play in real time."""
    require_positive("fps", fps)
    every = frame_interval(control_rate, fps)
    if not np.isclose(every * fps, control_rate):
        raise SpecError(
            f"fps = {fps!r} does not divide the control rate ({control_rate:g} Hz), so the "
            "video would not play in real time; allowed: a whole divisor of the control rate "
            f"(such as {DEFAULT_FPS} at 1 kHz)"
        )
    return every


def _zero_action(space: gym.spaces.Box) -> Policy:
    zero = np.zeros(space.shape, dtype=space.dtype)
    return lambda obs: zero


def _annotate(frame: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """``frame`` with the time and the line-of-sight rate error (deg/s) in its top left corner."""
    from PIL import Image, ImageDraw

    error = np.rad2deg(info["los_rate_error"])
    text = (
        f"t = {info['time']:6.3f} s   LOS rate error az {error[0]:+.3f}  el {error[1]:+.3f} deg/s"
    )
    image = Image.fromarray(frame)
    ImageDraw.Draw(image).text((6, 4), text, fill=(255, 255, 255))
    return np.asarray(image)
