"""What a reinforcement-learning user relies on: the reward's documented scale, held actions
(``action_repeat``), a video rate for rendering, and ``GimbalVecEnv``'s id-first signature."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from gimbal_sim.env import GimbalEnv, GimbalVectorEnv
from gimbal_sim.scenario.task_spec import TaskSpec
from gimbal_sim.validation import SpecError

SWAY = "gimbal_sim/Sway-v0"


def _documented_reward(info: dict, task: TaskSpec, torque_limit: np.ndarray) -> float:
    """The docstring's table, term by term: −Σ w · ½ Σ_axes (error / scale)²."""
    terms = [
        (task.rate_weight, info["los_rate_error"] / task.rate_scale),
        (task.angle_weight, info["pointing_error"] / task.angle_scale),
        (task.effort_weight, info["motor_torque"] / torque_limit),
    ]
    return -sum(weight * 0.5 * float(np.sum(z**2)) for weight, z in terms)


def test_reward_is_the_documented_mean_square_per_tick():
    env = GimbalEnv(scenario="torque-stabilize", action_mode="rate")
    model = env.loop.plant.model
    limit = np.array(
        [model.actuator(n).ctrlrange[1] for n in ("azimuth_motor", "elevation_motor")]
    )
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    rewards = []
    for _ in range(200):
        # ±1 °/s on the rate command: an exploring residual policy
        _, reward, _, _, info = env.step(rng.uniform(-0.05, 0.05, 2))
        expected = _documented_reward(info, env._task.task, limit)
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-15)
        rewards.append(reward)
    # of order one per tick, not thousands
    assert -20 < np.mean(rewards) < -0.01


def test_a_held_action_is_the_same_ticks_and_the_mean_reward():
    repeat, steps = 5, 4
    held = GimbalEnv(scenario="sway", action_repeat=repeat)
    single = GimbalEnv(scenario="sway")
    assert held.dt == pytest.approx(repeat * single.dt, rel=1e-15)
    obs, _ = held.reset(seed=7)
    np.testing.assert_array_equal(obs, single.reset(seed=7)[0])
    rng = np.random.default_rng(1)
    for _ in range(steps):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, reward, terminated, _, info = held.step(action)
        ticks = [single.step(action) for _ in range(repeat)]
        # the same ticks, row by row: the last tick's observation and truth, bit for bit
        np.testing.assert_array_equal(obs, ticks[-1][0])
        np.testing.assert_array_equal(info["los_rate_error"], ticks[-1][4]["los_rate_error"])
        assert reward == pytest.approx(np.mean([t[1] for t in ticks]), rel=1e-12)
        assert terminated is False


def test_action_repeat_shortens_the_episode_and_is_checked():
    envs = GimbalVectorEnv(num_envs=2, scenario="sway", action_repeat=10)
    assert envs.max_episode_steps == 500  # 5 s at 1 kHz, 10 ticks a step
    for bad in (0, 2.5, "10"):
        with pytest.raises(SpecError, match="action_repeat"):
            TaskSpec(action_repeat=bad)


@pytest.mark.parametrize(("repeat", "every"), [(1, 20), (10, 2), (40, 1)])
def test_render_fps_is_a_video_rate(repeat, every):
    env = GimbalEnv(scenario="sway", action_repeat=repeat)
    step_rate = 1000.0 / repeat
    assert env.render_every == every
    assert env.metadata["render_fps"] == pytest.approx(step_rate / every)
    assert GimbalVectorEnv(num_envs=1, scenario="sway", action_repeat=repeat).metadata[
        "render_fps"
    ] == pytest.approx(step_rate / every)


def test_render_without_a_mode_warns_as_gymnasium_does():
    env = gym.make(SWAY)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.unwrapped.render() is None
    envs = GimbalVectorEnv(num_envs=1, scenario="sway")
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert envs.render() is None


def test_rgb_array_list_keeps_a_frame_every_render_every_steps():
    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
    except Exception as err:  # mujoco raises several kinds when no GL context loads
        pytest.skip(f"no OpenGL back end: {err}")
    with gym.make(SWAY, render_mode="rgb_array_list") as env:
        env.reset(seed=0)
        zero = np.zeros(2, dtype=np.float32)
        for _ in range(45):
            env.step(zero)
        frames = env.render()
        # the reset's and steps 20 and 40: 0.045 s of a 50 fps video
        assert len(frames) == 3 and frames[0].shape == (360, 480, 3)
        assert env.render() == []


@pytest.mark.rl
def test_gimbal_vec_env_takes_the_id_first_as_make_vec_does():
    pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is not installed")
    from gimbal_sim.env.sb3 import GimbalVecEnv

    env = GimbalVecEnv(SWAY, num_envs=2)
    reference = gym.make_vec(SWAY, num_envs=2, vectorization_mode="vector_entry_point")
    assert env.num_envs == 2 and env.scenario == reference.scenario
    assert env.max_episode_steps == reference.max_episode_steps == 5000
    held = GimbalVecEnv(SWAY, 2, action_repeat=10)
    assert held.max_episode_steps == 500 and held.dt == pytest.approx(0.01)
    with pytest.raises(SpecError, match="CartPole-v1"):
        GimbalVecEnv("CartPole-v1", num_envs=2)
