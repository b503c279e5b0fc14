"""GimbalVecEnv against Stable-Baselines3's own checker, DummyVecEnv and PPO (``-m rl``)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import gimbal_sim  # noqa: F401  (registers the ids)

pytestmark = pytest.mark.rl
pytest.importorskip(
    "stable_baselines3", reason="Stable-Baselines3 is not installed (pip install -e '.[rl]')"
)

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan  # noqa: E402

from gimbal_sim.env import GimbalVectorEnv  # noqa: E402
from gimbal_sim.env.sb3 import GimbalVecEnv  # noqa: E402
from gimbal_sim.validation import SpecError  # noqa: E402

# Random carrier phases make every gimbal's run depend on its seed; ideal sensors and
# the pass-through filter keep the sensor noise out, whose streams are shared across a
# batch's rows (not yet drawn per gimbal), so rows can be compared with single envs.
EXACT = {"scenario": "vibration", "sensors": "ideal", "filter": "passthrough"}


@pytest.mark.parametrize("mode", ["rate", "torque"])
def test_sb3_check_env_passes_on_the_single_env(mode):
    env = gym.make("gimbal_sim/Sway-v0", action_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    env.reset(seed=0)
    _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert type(reward) is float
    assert type(terminated) is bool and type(truncated) is bool


def test_ppo_learns_a_few_hundred_steps_without_nan():
    env = VecCheckNan(
        GimbalVecEnv(num_envs=4, max_episode_steps=100, scenario="sway"), raise_exception=True
    )
    env.seed(0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps == 512


def _torque_plan(n: int, steps: int) -> np.ndarray:
    """Elevation torques that drive each gimbal to its stop at a different step, on random
    azimuth torques: terminations at different steps, and truncations."""
    rng = np.random.default_rng(1)
    plan = rng.uniform(-1.0, 1.0, (steps, n, 2)).astype(np.float32)
    plan[:, :, 1] = np.linspace(0.4, 1.0, n, dtype=np.float32)
    return plan


def test_same_step_resets_equal_dummy_vec_env_of_single_envs():
    n, limit, seed = 3, 120, 11
    ours = GimbalVecEnv(num_envs=n, max_episode_steps=limit, action_mode="torque", **EXACT)
    make = lambda: gym.make(  # noqa: E731
        "gimbal_sim/Gimbal-v0", max_episode_steps=limit, action_mode="torque", **EXACT
    )
    reference = DummyVecEnv([make] * n)
    ours.seed(seed)
    reference.seed(seed)
    np.testing.assert_array_equal(ours.reset(), reference.reset())
    ends = {"terminated": 0, "truncated": 0}
    for actions in _torque_plan(n, 300):
        obs, rewards, dones, infos = ours.step(actions)
        ref_obs, ref_rewards, ref_dones, ref_infos = reference.step(actions)
        assert obs.dtype == np.float32 and rewards.dtype == np.float32
        assert dones.dtype == bool
        np.testing.assert_array_equal(obs, ref_obs)
        np.testing.assert_array_equal(rewards, ref_rewards)
        np.testing.assert_array_equal(dones, ref_dones)
        for i in range(n):
            truncated = ref_infos[i]["TimeLimit.truncated"]
            assert infos[i]["TimeLimit.truncated"] is truncated
            assert infos[i]["time"] == ref_infos[i]["time"]
            assert ("terminal_observation" in infos[i]) is bool(dones[i])
            if dones[i]:
                np.testing.assert_array_equal(
                    infos[i]["terminal_observation"], ref_infos[i]["terminal_observation"]
                )
                assert ours.reset_infos[i]["time"] == reference.reset_infos[i]["time"]
                ends["truncated" if truncated else "terminated"] += 1
    assert ends["terminated"] >= n and ends["truncated"] >= 1, ends


def test_episode_end_against_the_native_vector_env():
    """All gimbals truncate together: the native env observes the last step, and the
    first observation of the next episode one step later; ours returns both at once."""
    n, limit = 3, 40
    ours = GimbalVecEnv(num_envs=n, max_episode_steps=limit, **EXACT)
    native = GimbalVectorEnv(num_envs=n, max_episode_steps=limit, **EXACT)
    ours.seed(5)
    np.testing.assert_array_equal(ours.reset(), native.reset(seed=5)[0])
    actions = np.random.default_rng(2).uniform(-1, 1, (limit, n, 2)).astype(np.float32)
    for k in range(limit):
        obs, _, dones, infos = ours.step(actions[k])
        native_obs, _, _, native_truncated, _ = native.step(actions[k])
        assert dones.all() == (k == limit - 1)
    assert native_truncated.all()
    for i in range(n):
        np.testing.assert_array_equal(infos[i]["terminal_observation"], native_obs[i])
        assert infos[i]["TimeLimit.truncated"] is True
    first, _, _, _, native_info = native.step(actions[0])
    np.testing.assert_array_equal(obs, first)
    assert [info["time"] for info in ours.reset_infos] == native_info["time"].tolist()


def test_seeds_reproduce_and_unseeded_resets_continue_the_streams():
    env = GimbalVecEnv(num_envs=2, max_episode_steps=10, **EXACT)
    env.seed(3)
    first = env.reset()
    again = env.reset()
    assert not np.array_equal(first, again)
    env.seed(3)
    np.testing.assert_array_equal(env.reset(), first)


def test_attributes_methods_and_wrappers_are_the_shared_configurations():
    env = GimbalVecEnv(num_envs=3, max_episode_steps=10, **EXACT)
    assert env.get_attr("max_episode_steps") == [10, 10, 10]
    assert env.get_attr("dt", indices=[1]) == [env.dt]
    assert env.has_attr("observation_names") and not env.has_attr("no_such_attribute")
    env.set_attr("label", "a")
    assert env.get_attr("label") == ["a"] * 3
    with pytest.raises(SpecError, match="share one configuration"):
        env.set_attr("label", "b", indices=[0])
    assert env.env_method("get_attr", "dt", indices=[0, 2]) == [[env.dt] * 3] * 2
    assert env.env_is_wrapped(gym.wrappers.TimeLimit) == [False] * 3
    with pytest.raises(SpecError, match="render_mode"):
        GimbalVecEnv(num_envs=1, render_mode="human")


def test_get_images_gives_a_frame_per_gimbal():
    env = GimbalVecEnv(num_envs=2, render_mode="rgb_array", **EXACT)
    env.reset()
    try:
        frames = env.get_images()
    except RuntimeError as err:  # no OpenGL back end on this machine
        pytest.skip(str(err))
    assert [f.shape for f in frames] == [(360, 480, 3)] * 2
    env.close()


def test_both_vector_envs_are_built_and_seeded_by_the_same_checks():
    """One builder (tests/env/test_builder.py): the same spaces and structure, the same
    refusals of the same bad seeds, and a list of seeds giving what the native
    environment gives."""
    ours = GimbalVecEnv(num_envs=2, max_episode_steps=10, **EXACT)
    native = GimbalVectorEnv(num_envs=2, max_episode_steps=10, **EXACT)
    assert ours.observation_space == native.single_observation_space
    assert ours.action_space == native.single_action_space
    assert ours.observation_structure == native.observation_structure
    assert ours.observation_names == native.observation_names
    for seed in (-1, [0, 1, 2], [0, "1"]):
        with pytest.raises(SpecError) as caught:
            ours.seed(seed)
        with pytest.raises(SpecError) as expected:
            native.reset(seed=seed)
        assert str(caught.value) == str(expected.value)
    ours.seed([7, 3])
    np.testing.assert_array_equal(ours.reset(), native.reset(seed=[7, 3])[0])
    # reset options it cannot apply are refused, not ignored
    ours.set_options({"controller_parameters": {"kp_azimuth": 1.2}})
    with pytest.raises(SpecError, match=r"set_options.*GimbalVecEnv takes none"):
        ours.reset()
