"""Frames and videos: what the ``overview`` camera shows, ``record`` and ``run --video``.

Everything that draws needs an OpenGL back end (EGL headless: tests/conftest.py
sets ``MUJOCO_GL`` for the suite, ``make_renderer`` chooses EGL where nothing
does); those tests skip, saying why, only where none loads.
"""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import gimbal_sim  # noqa: F401  (registers the ids)
from gimbal_sim.analysis.video import record
from gimbal_sim.cli import main
from gimbal_sim.env.rendering import CAMERA, HEIGHT, WIDTH, make_renderer
from gimbal_sim.validation import SpecError

SWAY = "gimbal_sim/Sway-v0"
SECONDS, FPS = 0.2, 50


@pytest.fixture(scope="module")
def gl() -> None:
    """Skip the test when no OpenGL back end loads (nothing else may skip it)."""
    try:
        renderer = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8)
    except Exception as err:  # mujoco raises several kinds when no GL context loads
        pytest.skip(f"no OpenGL back end: {err}")
    renderer.close()


@pytest.fixture
def sway():
    with gym.make(SWAY, render_mode="rgb_array") as env:
        yield env


def test_rgb_array_frame_is_a_picture(gl, sway):
    sway.reset(seed=0)
    frame = sway.render()
    assert frame.shape == (HEIGHT, WIDTH, 3)
    assert frame.dtype == np.uint8
    # a blank (or one-colour) frame has no variance; the scene has sky, deck and payload
    assert frame.astype(float).var() > 100.0


def _payload_mask(renderer, plant) -> np.ndarray:
    """Pixels of the camera body (the payload's main geom) in the overview camera."""
    renderer.update_scene(plant.data[0], camera=CAMERA)
    segments = renderer.render()
    geom = plant.model.geom("camera_body").id
    return (segments[..., 0] == geom) & (segments[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)


def test_payload_moves_on_a_swaying_carrier(gl, sway):
    sway.reset(seed=0)
    plant = sway.unwrapped.loop.plant
    segmentation = make_renderer(plant.model)
    segmentation.enable_segmentation_rendering()
    try:
        first, mask0 = sway.render(), _payload_mask(segmentation, plant)
        # a quarter period of the 1 Hz, 2° pitch sway: the carrier at its most
        # tilted, the payload (0.22 m above its pivot) shifted by ~8 mm
        for _ in range(250):
            sway.step(np.zeros(2, dtype=np.float32))
        second, mask1 = sway.render(), _payload_mask(segmentation, plant)
    finally:
        segmentation.close()
    assert mask0.sum() > 500, "the payload should fill a good part of the frame"
    assert (mask0 != mask1).sum() > 50
    assert np.abs(first.astype(int) - second).mean() > 0.3


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_record_writes_a_real_time_video(gl, tmp_path, suffix):
    seen = []

    def policy(obs):
        seen.append(obs.shape)
        return np.zeros(2, dtype=np.float32)

    path = record(
        SWAY, policy, seconds=SECONDS, path=tmp_path / f"episode{suffix}", fps=FPS, seed=1
    )
    assert path == tmp_path / f"episode{suffix}"
    frames = imageio.mimread(path)
    assert abs(len(frames) - SECONDS * FPS) <= 1
    assert frames[0].shape[:2] == (HEIGHT, WIDTH)
    assert seen == [(15,)] * round(SECONDS * 1000)


def test_record_refuses_an_unknown_suffix(tmp_path):
    with pytest.raises(SpecError, match=r"episode\.avi.*'\.avi'.*\.mp4, \.gif"):
        record(SWAY, path=tmp_path / "episode.avi")
    assert not list(tmp_path.iterdir())


def test_record_refuses_an_fps_that_is_not_real_time(tmp_path):
    with pytest.raises(SpecError, match="fps = 30 does not divide the control rate"):
        record(SWAY, seconds=SECONDS, path=tmp_path / "episode.gif", fps=30)


def test_record_without_the_extra_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import now raises ImportError
    with pytest.raises(ImportError, match=r"imageio_ffmpeg.*gimbal-sim\[video\]"):
        record(SWAY, path=tmp_path / "episode.mp4")


def test_run_video_writes_it_beside_the_other_outputs(gl, tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--duration", "0.2", "--settle", "0.1", "--out", str(out), "--quiet"]
    assert main([*argv, "--video", "episode.mp4"]) == 0
    assert {p.name for p in out.iterdir()} == {
        "metrics.json",
        "record.npz",
        "timeplot.png",
        "episode.mp4",
    }
    assert abs(len(imageio.mimread(out / "episode.mp4")) - 0.2 * FPS) <= 1


def test_run_video_with_a_bad_suffix_fails_before_running(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--duration", "0.2", "--settle", "0.1", "--out", str(out), "--quiet"]
    assert main([*argv, "--video", "episode.avi"]) == 2
    assert "'.avi'" in capsys.readouterr().err
    assert not out.exists()


_HEADLESS_IMPORT_AND_FRAME = """
import os

import gymnasium as gym
import mujoco

before = dict(os.environ)  # after the dependencies, which may set their own variables
import gimbal_sim

assert dict(os.environ) == before, "import gimbal_sim changed os.environ"
with gym.make("gimbal_sim/Sway-v0", render_mode="rgb_array") as env:
    env.reset(seed=0)
    frame = env.render()
assert frame.shape == (360, 480, 3) and frame.astype(float).var() > 100.0, frame.shape
"""


def test_import_leaves_the_environment_alone_and_headless_frames_still_draw(gl):
    # conftest.py chose EGL for this process when headless; elsewhere EGL may be missing
    if os.environ.get("MUJOCO_GL") != "egl":
        pytest.skip("the suite does not render through EGL here")
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")
    }
    done = subprocess.run(
        [sys.executable, "-c", _HEADLESS_IMPORT_AND_FRAME],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
