"""The outcome kernel (gimbal_sim.env.outcome) on made-up rows, against the design notes'
formulas written out here in NumPy: the observation's fields (gyro columns IMU z and y,
asin of the elevation pair's mean over −g, (a₊ − a₋)/(2d)), non-finite reads 0 and the
clamp to the bounds; the reward's documented formula by hand; termination, the running
sums and every info entry; the info read row by row equal to the info as arrays."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from gimbal_sim.env.info import INFO_KEYS, SCALAR_INFO_KEYS, RowInfo
from gimbal_sim.env.observation import OBSERVATION_SIZE, OBSERVATION_STRUCTURE
from gimbal_sim.env.outcome import Outcome, outcome_rows
from gimbal_sim.signals import SensorGeometry

B, DT, STOP, G = 4, 1e-3, 1.2, 9.80665
DISTANCE = (0.05, 0.04)
SCALES = np.array([0.02, 0.02, 1e-3, 2e-3, 0.5, 0.25])
WEIGHTS = 0.5 * np.array([1.0, 2.0, 0.01])


def _inputs(rng):
    """One tick's arrays for B gimbals; row 1 diverged, row 2 at the stop and clipped."""
    tick = {
        "rate": rng.normal(0, 0.1, (B, 2)),
        "gyro": rng.normal(0, 0.1, (B, 3)),
        "pairs": rng.normal(0, 2.0, (B, 2, 2)),
        "encoder": rng.uniform(-1, 1, (B, 2)),
        "command": rng.normal(0, 0.05, (B, 2)),
        "drift": rng.normal(0, 1e-3, (B, 2)),
        "previous_action": rng.uniform(-1, 1, (B, 2)),
        "imu_rate": rng.normal(0, 0.05, (B, 3)),
        "rate_offset": rng.normal(0, 0.01, (B, 2)),
        "torque": rng.normal(0, 0.1, (B, 2)),
        "joint_angle": rng.uniform(-1, 1, (B, 2)),
        "time": np.full(B, 0.25),
        "carrier_position": rng.normal(size=(B, 6)),
        "carrier_velocity": rng.normal(size=(B, 6)),
        "gyro_bias": rng.normal(0, 1e-3, (B, 3)),
        "diverged": np.array([False, True, False, False]),
        "clipped": np.array([False, False, True, False]),
    }
    tick["joint_angle"][2, 1] = -STOP  # exactly at the stop counts
    return tick


def _outcome(high=None):
    high = np.full(OBSERVATION_SIZE, 100.0, dtype=np.float32) if high is None else high
    geometry = SensorGeometry(pair_distance=np.array(DISTANCE), gravity=G)
    return Outcome(B, geometry, -high, high, SCALES, WEIGHTS, DT, STOP)


def _run(outcome, tick):
    outcome_rows(outcome.kernel_state(), *tick.values())
    return outcome.kernel_state()


@pytest.fixture
def tick():
    return _inputs(np.random.default_rng(5))


def test_the_observation_is_the_design_notes_formulas(tick):
    state = _run(_outcome(), tick)
    s = OBSERVATION_STRUCTURE
    plus, minus = tick["pairs"][..., 0], tick["pairs"][..., 1]
    expected = {
        "estimated_rate": tick["rate"],
        "gyro_rate": tick["gyro"][:, [2, 1]],  # azimuth: IMU z, elevation: IMU y
        "pair_angle": np.arcsin(np.clip(-(plus[:, 1:] + minus[:, 1:]) / (2 * G), -1, 1)),
        "pair_angular_acceleration": (plus - minus) / (2 * np.array(DISTANCE)),
        "encoder": tick["encoder"],
        "rate_command": tick["command"],
        "gyro_drift_estimate": tick["drift"],
        "previous_action": tick["previous_action"],
    }
    assert expected.keys() == s.keys()
    for name, value in expected.items():
        # float32 observation; libm's asin against NumPy's within that rounding
        np.testing.assert_allclose(state.obs[:, s[name]], value, rtol=1e-6, err_msg=name)


def test_non_finite_reads_zero_then_each_element_is_clamped(tick):
    high = np.full(OBSERVATION_SIZE, 0.5, dtype=np.float32)
    tick["rate"][0] = [np.nan, np.inf]
    tick["encoder"][0] = [3.0, -3.0]
    tick["pairs"][0, 1] = [2 * G, 2 * G]  # sine −2: asin of the clip, −π/2, then clamped
    tick["drift"] = np.empty((0, 2))  # a filter without a drift estimate: zeros
    state = _run(_outcome(high), tick)
    s = OBSERVATION_STRUCTURE
    np.testing.assert_array_equal(state.obs[0, s["estimated_rate"]], [0.0, 0.0])
    np.testing.assert_array_equal(state.obs[0, s["encoder"]], [0.5, -0.5])
    np.testing.assert_array_equal(state.obs[0, s["pair_angle"]], [-0.5])
    np.testing.assert_array_equal(state.obs[:, s["gyro_drift_estimate"]], 0.0)
    assert np.all(np.abs(state.obs) <= 0.5)


def test_the_reward_termination_and_info_by_hand(tick):
    outcome = _outcome()
    state = _run(outcome, tick)
    los = tick["imu_rate"][:, [2, 1]]
    reference = tick["command"] - tick["rate_offset"]
    error = los - reference
    theta = error * DT  # from a zero pointing error
    for i in range(B):
        mean_squares = [
            0.5 * sum((x[i, a] / SCALES[2 * k + a]) ** 2 for a in range(2))
            for k, x in enumerate((error, theta, tick["torque"]))
        ]
        weights = 2 * WEIGHTS  # as the task gives them (TaskSpec's)
        by_hand = -sum(w * m for w, m in zip(weights, mean_squares, strict=True))
        expected = 0.0 if tick["diverged"][i] else by_hand
        assert state.reward[i] == pytest.approx(expected, rel=1e-12, abs=0.0), i
    np.testing.assert_array_equal(state.terminated, [False, True, True, False])
    np.testing.assert_array_equal(outcome.clipped_steps, [0, 0, 1, 0])
    _, _, _, info = outcome.result()
    eager = {
        "time": tick["time"],
        "los_rate": los,
        "reference": reference,
        "los_rate_error": error,
        "pointing_error": theta,
        "carrier_position": tick["carrier_position"],
        "carrier_velocity": tick["carrier_velocity"],
        "motor_torque": tick["torque"],
        "gyro_bias": tick["gyro_bias"],
        "diverged": tick["diverged"],
        "at_stop": np.array([False, False, True, False]),
        "action_clipped": tick["clipped"],
        "clipped_steps": np.array([0, 0, 1, 0]),
    }
    assert list(info) == list(INFO_KEYS) == list(eager)
    for key, value in eager.items():
        np.testing.assert_allclose(info[key], value, rtol=1e-15, atol=0, err_msg=key)
        assert info[key].dtype == np.asarray(value).dtype, key
    # again: θ accumulates, the clipped steps count
    _run(outcome, tick)
    np.testing.assert_allclose(outcome.pointing_error, theta + error * DT, rtol=1e-15)
    np.testing.assert_array_equal(outcome.clipped_steps, [0, 0, 2, 0])
    outcome.reset(np.array([2]))
    np.testing.assert_array_equal(outcome.pointing_error[2], [0.0, 0.0])
    assert outcome.clipped_steps[2] == 0


def test_a_gimbals_info_row_is_that_row_of_the_arrays(tick):
    outcome = _outcome()
    _run(outcome, tick)
    _, _, _, info = outcome.result()
    extra = info.with_entries({"los_jitter_urad": np.arange(2.0 * B).reshape(B, 2)})
    for i in range(B):
        row = extra.row(i)
        assert list(row) == [*INFO_KEYS, "los_jitter_urad"]
        for key, value in row.items():
            if key in SCALAR_INFO_KEYS:
                assert type(value) in (bool, int, float) and value == extra[key][i], key
            else:
                np.testing.assert_array_equal(value, extra[key][i], err_msg=key)
    assert math.isclose(extra.row(0)["time"], 0.25)


def test_the_info_keeps_its_steps_values(tick):
    """An info read after later ticks gives its own tick's values (one copy at the step)."""
    outcome = _outcome()
    _run(outcome, tick)
    obs, reward, terminated, info = outcome.result()
    before = {key: np.array(value) for key, value in info.items()}
    tick["time"] = tick["time"] + 1.0
    tick["clipped"] = ~tick["clipped"]
    _run(outcome, tick)
    for key, value in before.items():
        np.testing.assert_array_equal(info[key], value, err_msg=key)
    assert not np.shares_memory(obs, outcome.kernel_state().obs)
    assert not np.shares_memory(reward, outcome.kernel_state().reward)
    assert not np.shares_memory(terminated, outcome.kernel_state().terminated)


def _same(a, b):
    assert list(a) == list(b)
    for key in b:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        assert type(a[key]) is type(b[key]), key


@pytest.mark.parametrize(
    "read",
    [
        lambda info: dict(info),
        lambda info: {**info},
        lambda info: info.copy(),
        lambda info: dict(info.items()),
        lambda info: dict(zip(info.keys(), info.values(), strict=True)),
        lambda info: {key: info.get(key) for key in info},
        lambda info: pickle.loads(pickle.dumps(info)),
        lambda info: copy.deepcopy(info),
    ],
)
def test_a_lazy_row_reads_as_the_eager_one_however_it_is_read(tick, read):
    outcome = _outcome()
    _run(outcome, tick)
    info = outcome.result()[3]
    for i in range(B):
        row = info.row(i)
        assert isinstance(row, dict) and isinstance(row, RowInfo)
        assert len(row) == len(INFO_KEYS) and "time" in row and list(row) == list(INFO_KEYS)
        _same(read(row), info.row_values(i))


def test_a_lazy_row_keeps_what_was_set_or_deleted_before_it_was_read(tick):
    outcome = _outcome()
    _run(outcome, tick)
    info = outcome.result()[3]
    row = info.row(2)
    row["episode"] = {"r": 1.0}
    row["time"] = -1.0
    del row["gyro_bias"]
    eager = info.row_values(2)
    assert row["episode"] == {"r": 1.0} and row["time"] == -1.0 and "gyro_bias" not in row
    assert row["clipped_steps"] == eager["clipped_steps"] == 1
    expected = {**eager, "time": -1.0, "episode": {"r": 1.0}}
    del expected["gyro_bias"]
    _same(dict(row), expected)
    assert "object at" not in repr(info.row(0))  # no placeholder left


def test_an_environments_info_is_the_truth_of_its_step():
    """Through the environment: the info's gyro bias is the sensor's true bias (read at
    the reset), its los_rate the truth's IMU rate (z, y), both of the step returned."""
    import gymnasium

    env = gymnasium.make("gimbal_sim/Sway-v0").unwrapped
    env.reset(seed=4)
    for _ in range(3):
        *_, info = env.step(np.array([0.2, -0.1], dtype=np.float32))
    truth = env._task.last_tick.truth
    np.testing.assert_array_equal(info["gyro_bias"], env.loop.sensors.gyro.true_bias[0])
    np.testing.assert_array_equal(info["los_rate"], truth.imu_rate[0, [2, 1]])
    assert info["time"] == truth.time[0]
    env.close()
