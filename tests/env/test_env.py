"""The Gymnasium environments: Gymnasium's checker on every registered scenario in both
action modes, determinism, truth kept out of the observation, the native vector
environment against SyncVectorEnv, and bad input."""

from __future__ import annotations

import copy
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gimbal_sim
from gimbal_sim.env import GimbalVectorEnv
from gimbal_sim.env.registration import shipped_envs
from gimbal_sim.env.task import INFO_KEYS
from gimbal_sim.testing import ContractViolation, check_vector_env
from gimbal_sim.validation import SpecError

IDS = sorted(shipped_envs())


@pytest.mark.parametrize("mode", ["rate", "torque"])
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_passes_without_warnings(env_id, mode):
    env = gymnasium.make(env_id, action_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_the_quick_start_runs():
    env = gymnasium.make("gimbal_sim/Sway-v0")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs.shape == (15,) and obs.dtype == np.float32
    assert isinstance(reward, float) and reward <= 0.0
    assert terminated is False and truncated is False
    assert set(info) == set(INFO_KEYS)
    assert env.spec.max_episode_steps == 5000  # sway.toml: 5 s at 1 kHz


def rollout(env, seed: int, steps: int = 200) -> list:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    actions = np.random.default_rng(99).uniform(-1, 1, (steps, 2)).astype(np.float32)
    for action in actions:
        obs, reward, *_ = env.step(action)
        out += [obs, np.float64(reward)]
    return out


def test_same_seed_same_trajectory_bit_for_bit():
    first = rollout(gymnasium.make("gimbal_sim/Sway-v0"), seed=3)
    again = rollout(gymnasium.make("gimbal_sim/Sway-v0"), seed=3)
    other = rollout(gymnasium.make("gimbal_sim/Sway-v0"), seed=4)
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert not all(np.array_equal(a, b) for a, b in zip(first, other, strict=True))


def test_the_observation_does_not_see_the_truth():
    """Truth that no sensor measures (the carrier's pose, the payload's attitude and line
    of sight) is altered in one of two identical runs: the observations stay bit for
    bit the same, while info reports the change."""
    envs = [gymnasium.make("gimbal_sim/Sway-v0").unwrapped for _ in range(2)]
    plant = envs[1].loop.plant
    step = plant.step

    def shifted(*args, **kwargs):
        truth = step(*args, **kwargs)
        truth.carrier_position[:] += 0.3
        truth.payload_rotation[:] = np.eye(3)
        truth.los_angles[:] = 1.0
        return truth

    plant.step = shifted
    observed = [env.reset(seed=1) for env in envs]
    np.testing.assert_array_equal(observed[0][0], observed[1][0])
    for _ in range(100):
        a, b = (env.step(np.array([0.1, -0.2], dtype=np.float32)) for env in envs)
        np.testing.assert_array_equal(a[0], b[0])
        assert not np.array_equal(a[4]["carrier_position"], b[4]["carrier_position"])


@pytest.mark.parametrize(
    ("env_id", "kwargs", "actions", "steps"),
    [
        # truncations every 40 steps: autoresets of all gimbals
        ("gimbal_sim/Sway-v0", {"max_episode_steps": 40}, None, 130),
        # torques driving some gimbals to the elevation stop: terminations and
        # autoresets while the others run on
        (
            "gimbal_sim/TorqueStabilize-v0",
            {"max_episode_steps": 400},
            lambda k: np.array([[0, 0.3], [0.2, -1], [1, 1]], dtype=np.float32),
            450,
        ),
        # the same through the fused tick (numba): each row is computed alone, so the
        # vector env equals single ones bit for bit across partial resets too
        (
            "gimbal_sim/TorqueStabilize-v0",
            {"max_episode_steps": 400, "fused": True},
            lambda k: np.array([[0, 0.3], [0.2, -1], [1, 1]], dtype=np.float32),
            450,
        ),
        # the jitter in the info: each gimbal's exposure windows restart at its own reset
        (
            "gimbal_sim/TorqueStabilize-v0",
            {"max_episode_steps": 400, "info_metrics": ("jitter",)},
            lambda k: np.array([[0, 0.3], [0.2, -1], [1, 1]], dtype=np.float32),
            450,
        ),
    ],
)
def test_vector_env_equals_sync_vector_env(env_id, kwargs, actions, steps):
    vector = gymnasium.make_vec(
        env_id, num_envs=3, vectorization_mode="vector_entry_point", **kwargs
    )
    assert vector.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    terminated = []
    step = vector.step

    def counting(action):
        out = step(action)
        terminated.append(out[2].copy())
        return out

    vector.step = counting
    check_vector_env(
        vector, lambda: gymnasium.make(env_id, **kwargs), seed=5, steps=steps, actions=actions
    )
    if env_id.endswith("TorqueStabilize-v0"):
        hits = np.array(terminated)
        assert hits[:, 1:].any() and not hits[:, 0].all()  # some terminated, not all at once


def test_check_vector_env_names_the_first_difference():
    kwargs = {"max_episode_steps": 20}
    vector = gymnasium.make_vec(
        "gimbal_sim/Sway-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs
    )
    wrong = lambda: gymnasium.make("gimbal_sim/Sway-v0", max_rate=0.1, **kwargs)  # noqa: E731
    with pytest.raises(ContractViolation, match=r"step \d+: .* differs from SyncVectorEnv"):
        check_vector_env(vector, wrong, seed=0, steps=10)


def test_a_non_finite_action_is_refused_and_changes_nothing():
    envs = [gymnasium.make("gimbal_sim/Sway-v0") for _ in range(2)]
    for env in envs:
        env.reset(seed=2)
    for bad in ([np.nan, 0.0], [0.0, np.inf], "up", [1.0, 2.0, 3.0]):
        with pytest.raises(SpecError, match="action"):
            envs[0].step(np.asarray(bad) if not isinstance(bad, str) else bad)
    for _ in range(30):
        a, b = (env.step(np.array([0.3, 0.1], dtype=np.float32)) for env in envs)
        np.testing.assert_array_equal(a[0], b[0])


def test_out_of_range_actions_are_clipped_and_counted():
    env = gymnasium.make("gimbal_sim/Sway-v0")
    env.reset(seed=0)
    *_, info = env.step(np.array([3.0, -0.5], dtype=np.float32))
    assert info["action_clipped"] is True and info["clipped_steps"] == 1
    obs, *_, info = env.step(np.array([0.5, -0.5], dtype=np.float32))
    assert info["action_clipped"] is False and info["clipped_steps"] == 1
    np.testing.assert_array_equal(obs[13:], [0.5, -0.5])  # the previous action, observed


def assert_same_tree(a, b):
    if isinstance(a, dict):
        assert list(a) == list(b)
        for key in a:
            assert_same_tree(a[key], b[key])
    elif isinstance(a, tuple | list):
        for x, y in zip(a, b, strict=True):
            assert_same_tree(x, y)
    else:
        np.testing.assert_array_equal(a, b)


def test_what_a_step_returns_is_the_callers_to_keep():
    """Observations and info arrays are new at every step: later steps and resets (which
    zero some of the task's state in place) leave the ones a caller kept unchanged."""
    single = gymnasium.make("gimbal_sim/Sway-v0")
    vector = GimbalVectorEnv(num_envs=2, max_episode_steps=3, scenario="sway")
    kept = []

    def keep(out):
        kept.append((out, copy.deepcopy(out)))

    keep(single.reset(seed=0))
    keep(vector.reset(seed=0))
    for k in range(12):
        keep(single.step(np.array([0.2, -0.1], dtype=np.float32)))
        keep(vector.step(np.full((2, 2), 0.2)))
        if k % 4 == 3:
            keep(single.reset(seed=k))
    single.reset(seed=1)
    vector.reset(seed=1)
    for out, then in kept:
        assert_same_tree(out, then)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scenario": "nope"}, "nope"),
        ({"filter": "wiener"}, "wiener"),
        ({"action_mode": "speed"}, "speed"),
        ({"max_rate": -1.0}, "max_rate"),
        ({"rate_weight": "high"}, "rate_weight"),
        ({"gains": 3}, "unknown argument.*gains"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_arguments_fail_before_anything_runs(kwargs, message):
    if kwargs.get("render_mode") == "human" and gimbal_sim.env.rendering.has_display():
        pytest.skip("a display exists here, so 'human' is available")
    with pytest.raises(SpecError, match=message):
        gymnasium.make("gimbal_sim/Gimbal-v0", **kwargs)


def test_a_users_scenario_file_through_the_generic_id(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[sensors]\npreset = "ideal"\n[env]\naction_mode = "torque"\n')
    env = gymnasium.make("gimbal_sim/Gimbal-v0", scenario=str(path))
    env.reset(seed=0)
    assert env.unwrapped._task.task.action_mode == "torque"
    bad = tmp_path / "bad.toml"
    bad.write_text("[env]\nmax_rate_deg_per_s = 'fast'\n")
    with pytest.raises(SpecError, match=r"bad.toml.*max_rate_deg_per_s"):
        gymnasium.make("gimbal_sim/Gimbal-v0", scenario=str(bad))


def test_domain_randomization_draws_each_gimbal_at_every_reset():
    randomize = {"inertia": [0.8, 1.2], "friction": [0.5, 1.5], "imbalance_m": 1e-3}
    env = gymnasium.make("gimbal_sim/Sway-v0", randomize=randomize).unwrapped
    plant = env.loop.plant
    nominal = plant.model
    draws = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        model = plant.models[0]
        ratio = model.body_mass[1:] / nominal.body_mass[1:]  # outer, inner frame, payload...
        friction = model.dof_frictionloss[-2:] / nominal.dof_frictionloss[-2:]
        draws.append((ratio[ratio != 1.0], friction))
        assert np.all((friction >= 0.5) & (friction <= 1.5))
    (a_mass, a_fric), (_, b_fric), (_, c_fric) = draws
    assert not np.array_equal(a_fric, b_fric)  # a new draw per seed
    np.testing.assert_array_equal(a_fric, c_fric)  # the same seed, the same plant
    assert a_mass.size == 3 and np.allclose(a_mass, a_mass[0]) and 0.8 <= a_mass[0] <= 1.2


def test_randomized_vector_env_equals_sync_vector_env():
    kwargs = {"max_episode_steps": 30, "randomize": {"inertia": [0.8, 1.2], "damping": [0.5, 2]}}
    vector = gymnasium.make_vec(
        "gimbal_sim/Sway-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs
    )
    check_vector_env(vector, lambda: gymnasium.make("gimbal_sim/Sway-v0", **kwargs), 7, 70)


def test_reset_options_set_the_controller_as_a_scenario_table_does():
    """``reset(options={"controller_parameters": ...})`` runs the whole episode, reset tick
    included, exactly as a scenario whose ``[controller]`` table holds those gains."""
    tuned = gymnasium.make(
        "gimbal_sim/Sway-v0", controller={"type": "pi", "kp": [1.2, 0.454], "ki": [30.0, 14.3]}
    )
    default = gymnasium.make("gimbal_sim/Sway-v0")
    first = tuned.reset(seed=4)[0]
    options = {"controller_parameters": {"kp_azimuth": 1.2, "ki_azimuth": 30.0}}
    np.testing.assert_array_equal(default.reset(seed=4, options=options)[0], first)
    action = np.array([0.3, -0.2], dtype=np.float32)
    for _ in range(50):
        np.testing.assert_array_equal(default.step(action)[0], tuned.step(action)[0])
    vector = gymnasium.make_vec(
        "gimbal_sim/Sway-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    per_gimbal = {"controller_parameters": {"kp_azimuth": [1.74, 1.2], "ki_azimuth": [54.7, 30.0]}}
    obs, _ = vector.reset(seed=[7, 4], options=per_gimbal)
    np.testing.assert_array_equal(obs[1], first)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"gains": {}}, "'gains' unknown; allowed: controller_parameters"),
        ({"controller_parameters": {"kq_azimuth": 1.0}}, "unknown parameter.*kq_azimuth"),
        ({"controller_parameters": {"kp_azimuth": 1e9}}, r"kp_azimuth = \[1000000000.0\]"),
        ({"controller_parameters": 3.0}, "not a dict of parameter values"),
        ("kp", "is not a dict"),
    ],
)
def test_bad_reset_options_are_refused_and_change_nothing(options, message):
    env = gymnasium.make("gimbal_sim/Sway-v0")
    twin = gymnasium.make("gimbal_sim/Sway-v0")
    env.reset(seed=1)
    twin.reset(seed=1)
    with pytest.raises(SpecError, match=message):
        env.reset(seed=2, options=options)
    action = np.zeros(2, dtype=np.float32)
    np.testing.assert_array_equal(env.step(action)[0], twin.step(action)[0])


def test_jitter_in_the_info_is_each_windows_rms_about_its_mean():
    """``info_metrics=("jitter",)``: at every step, the RMS about the mean of the pointing
    errors of the last complete 10-tick window since the reset (the reset's own tick the
    first), recomputed here from the info's ``pointing_error`` with numpy's std; NaN
    before the first window; absent by default."""
    env = gymnasium.make("gimbal_sim/Sway-v0", info_metrics=("jitter",))
    _, info = env.reset(seed=3)
    errors, reported = [info["pointing_error"]], [info["los_jitter_urad"]]
    for _ in range(34):
        *_, info = env.step(np.zeros(2, dtype=np.float32))
        errors.append(info["pointing_error"])
        reported.append(info["los_jitter_urad"])
    errors, reported = np.array(errors), np.array(reported)
    assert np.isnan(reported[:9]).all()
    for k in range(9, len(errors)):
        start = (k + 1) // 10 * 10 - 10
        expected = np.std(errors[start : start + 10], axis=0) * 1e6
        np.testing.assert_allclose(reported[k], expected, rtol=1e-9)
    assert np.all(reported[9:] > 0)
    _, info = gymnasium.make("gimbal_sim/Sway-v0").reset(seed=3)
    assert "los_jitter_urad" not in info
    with pytest.raises(SpecError, match="info_metrics = 'smear' is not recognised"):
        gymnasium.make("gimbal_sim/Sway-v0", info_metrics=("smear",))
    with pytest.raises(SpecError, match="info_metrics = 'jitter' is not a list"):
        gymnasium.make("gimbal_sim/Sway-v0", info_metrics="jitter")
