"""The observation's one table (``OBSERVATION_FIELDS``) against what the environments
observe: the derived names, slices and bounds at known places of a real observation
(each field recomputed from the tick's measurement and estimate by the formulas of the
design notes), the fused kernel writing at whatever offsets it is handed, and the
docstring's table."""

from __future__ import annotations

import inspect
import math

import gymnasium
import mujoco
import numpy as np
import pytest

import gimbal_sim  # noqa: F401  (registers the ids)
from gimbal_sim.env import GimbalEnv, GimbalVectorEnv
from gimbal_sim.env.observation import (
    OBSERVATION_FIELDS,
    OBSERVATION_NAMES,
    OBSERVATION_OFFSETS,
    OBSERVATION_SIZE,
    OBSERVATION_STRUCTURE,
    ObservationField,
    ObservationOffsets,
    observation_table,
)

# the layout users index by name (README, trained policies): a change is a new version
PUBLISHED_NAMES = (
    "estimated_rate_azimuth",
    "estimated_rate_elevation",
    "gyro_rate_azimuth",
    "gyro_rate_elevation",
    "pair_angle_elevation",
    "pair_angular_acceleration_azimuth",
    "pair_angular_acceleration_elevation",
    "encoder_azimuth",
    "encoder_elevation",
    "rate_command_azimuth",
    "rate_command_elevation",
    "gyro_drift_estimate_azimuth",
    "gyro_drift_estimate_elevation",
    "previous_action_azimuth",
    "previous_action_elevation",
)


@pytest.fixture(scope="module")
def sway():
    env = gymnasium.make("gimbal_sim/Sway-v0").unwrapped
    yield env
    env.close()


def test_names_and_slices_follow_the_table():
    assert OBSERVATION_NAMES == PUBLISHED_NAMES
    assert OBSERVATION_SIZE == len(PUBLISHED_NAMES)
    covered = []
    for field in OBSERVATION_FIELDS:
        where = OBSERVATION_STRUCTURE[field.name]
        assert OBSERVATION_NAMES[where] == tuple(f"{field.name}_{a}" for a in field.axes)
        assert getattr(OBSERVATION_OFFSETS, field.name) == where.start
        covered += range(where.start, where.stop)
    assert covered == list(range(OBSERVATION_SIZE))  # contiguous, in order, no gaps


def test_a_field_must_name_axes_and_a_bound_the_table_knows():
    with pytest.raises(ValueError, match="axes must be a run of"):
        ObservationField("x", ("elevation", "azimuth"), "1", "action", "", "")
    with pytest.raises(ValueError, match="bound a key of BOUNDS"):
        ObservationField("x", ("azimuth",), "1", "speed", "", "")


def test_every_environment_exposes_the_structure(sway):
    vector = GimbalVectorEnv(num_envs=2, scenario="sway")
    for env in (sway, vector):
        assert env.observation_names == OBSERVATION_NAMES
        assert env.observation_structure == OBSERVATION_STRUCTURE
        assert env.observation_structure is not OBSERVATION_STRUCTURE  # the env's own
    assert vector.single_observation_space.shape == (OBSERVATION_SIZE,)
    vector.close()


def test_the_bounds_sit_where_the_structure_says(sway):
    """Each field's bound from the scenario's sensor ranges and the model's stop."""
    high, s = sway.observation_space.high, OBSERVATION_STRUCTURE
    sensors = sway.scenario.sensors
    rate = sensors.gyro.range
    model = sway.loop.plant.model
    stop = abs(model.jnt_range[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "elevation")])
    distance = sway.loop.plant.geometry.pair_distance
    expected = {
        "estimated_rate": [rate, rate],
        "gyro_rate": [rate, rate],
        "pair_angle": [math.pi / 2],
        "pair_angular_acceleration": sensors.accelerometer.range / distance,
        "encoder": [2 * math.pi, stop.min()],
        "rate_command": [rate, rate],
        "gyro_drift_estimate": [rate, rate],
        "previous_action": [1.0, 1.0],
    }
    assert expected.keys() == s.keys()
    for name, value in expected.items():
        np.testing.assert_allclose(high[s[name]], value, rtol=1e-7, err_msg=name)
    np.testing.assert_array_equal(sway.observation_space.low, -high)


def _expected_fields(tick, action):
    """Each field recomputed from the tick by the design notes' formulas."""
    m, est = tick.measurement, tick.estimate
    plus, minus = m.accel_pairs[0, :, 0], m.accel_pairs[0, :, 1]
    geometry = (0.05, 9.80665)  # the shipped model's pair distance (m) and g (m/s²)
    drift = est.gyro_drift[0] if est.gyro_drift is not None else np.zeros(2)
    return {
        "estimated_rate": est.rate[0],
        "gyro_rate": m.gyro[0, [2, 1]],  # azimuth: IMU z, elevation: IMU y
        "pair_angle": [np.arcsin(np.clip(-(plus[1] + minus[1]) / (2 * geometry[1]), -1, 1))],
        "pair_angular_acceleration": (plus - minus) / (2 * geometry[0]),
        "encoder": m.encoder[0],
        "rate_command": tick.command[0],
        "gyro_drift_estimate": np.where(np.isfinite(drift), drift, 0.0),  # NaN reads 0
        "previous_action": action,
    }


@pytest.mark.parametrize("fused", [False, True])
def test_each_field_holds_its_value_at_its_slice(fused):
    """A reset's zero-action observation, then a known rate command through the action."""
    env = gymnasium.make("gimbal_sim/Sway-v0", fused=fused).unwrapped
    obs, _ = env.reset(seed=0)
    s = env.observation_structure
    np.testing.assert_array_equal(obs[s["previous_action"]], [0.0, 0.0])
    np.testing.assert_array_equal(obs[s["rate_command"]], [0.0, 0.0])  # Sway holds still
    action = np.array([0.5, -0.25], dtype=np.float32)
    for _ in range(3):
        obs, *_ = env.step(action)
    np.testing.assert_array_equal(obs[s["previous_action"]], action)
    max_rate = env._task.task.max_rate
    np.testing.assert_allclose(obs[s["rate_command"]], action * max_rate, rtol=1e-6)
    for name, value in _expected_fields(env._task.last_tick, action).items():
        np.testing.assert_allclose(
            obs[s[name]], np.asarray(value, dtype=np.float32), rtol=1e-6, atol=0, err_msg=name
        )
    env.close()


def test_the_kernel_writes_each_field_at_the_offsets_it_is_handed(sway):
    """The fields in the reverse order: the kernel's observation, read through that
    layout, holds each field's value by the design notes' formulas (the offsets are an
    argument, not literals)."""
    from gimbal_sim.env.outcome import Outcome, outcome_rows

    sway.reset(seed=2)
    for _ in range(5):
        sway.step(np.array([0.3, -0.6], dtype=np.float32))
    task, tick = sway._task, sway._task.last_tick
    action = task.previous_action
    fields = OBSERVATION_FIELDS[::-1]
    stops = np.cumsum([f.width for f in fields])
    reordered = {
        f.name: slice(int(b) - f.width, int(b)) for f, b in zip(fields, stops, strict=True)
    }
    offsets = ObservationOffsets(**{name: s.start for name, s in reordered.items()})
    permutation = np.concatenate(
        [np.arange(OBSERVATION_SIZE)[OBSERVATION_STRUCTURE[f.name]] for f in fields]
    )
    outcome = Outcome(
        1, task.geometry, task.low[permutation], task.high[permutation],
        np.ones(6), np.ones(3), task.dt, 1.0,
    )  # fmt: skip
    state = outcome.kernel_state()._replace(offsets=offsets)
    truth, zeros = tick.truth, np.zeros((1, 2))
    outcome_rows(
        state, tick.estimate.rate, tick.measurement.gyro, tick.measurement.accel_pairs,
        tick.measurement.encoder, tick.command, tick.estimate.gyro_drift, action,
        truth.imu_rate, zeros, truth.motor_torque, truth.joint_angle, truth.time,
        truth.carrier_position, truth.carrier_velocity, np.zeros((1, 3)),
        np.zeros(1, dtype=bool), np.zeros(1, dtype=bool),
    )  # fmt: skip
    for name, value in _expected_fields(tick, action[0]).items():
        np.testing.assert_allclose(
            state.obs[0, reordered[name]], np.asarray(value, dtype=np.float32), rtol=1e-6,
            err_msg=name,
        )  # fmt: skip


def test_the_docstring_table_is_the_fields_table():
    doc = inspect.cleandoc(GimbalEnv.__doc__)
    assert observation_table() in doc
    assert f"``Box(-high, high, ({OBSERVATION_SIZE},), float32)``" in doc
