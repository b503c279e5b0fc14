"""The controllers' row kernels against independent references: the PI/PID law and its
anti-windup against a hand-written discrete PID, the observer against scipy's lfilter of
its Q-filter, the shaping chain against scipy's sosfilt; the composed row kernel (what the
fast path calls) against the controllers' own step, bit for bit."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.control import (
    DisturbanceObserver,
    DisturbanceObserverSpec,
    PointingController,
    RateController,
    RateControllerSpec,
    ShapingSection,
    TorqueShaping,
    make_controller,
    observer_coefficients,
)
from gimbal_sim.control.base import controller_restart_row, controller_row, controller_rows
from gimbal_sim.control.shaping import discretize
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, OK
from gimbal_sim.signals import Estimate, Measurement
from gimbal_sim.testing import check_controller

DT = 1e-3
SECTIONS = [
    {"type": "notch", "frequency_hz": 150.0, "width_hz": 60.0},
    {"type": "lowpass", "frequency_hz": [300.0, 250.0]},
    {"type": "leadlag", "frequency_hz": 40.0, "phase_deg": -20.0},
]
FULL_CHAIN = {
    "type": "pid_dob_ff",
    "pointing": {"kp": 20.0, "ki": 40.0},
    "calibration": {"duration": 0.01},
    "shaping": SECTIONS,
}


def _reference_pid(spec, kp, ki, command, rate, elevation, feedforward, dt):
    """RateController's docstring law, written out per gimbal, axis and tick in Python
    floats: forward-Euler integral, backward-Euler filtered derivative, the azimuth secant
    and each anti-windup as defined there. Arrays (B, T, 2); elevation (B, T)."""
    batch, ticks, _ = command.shape
    kd, tau, limit = spec.kd, spec.derivative_time_constant, spec.output_limit
    out = np.empty((batch, ticks, 2))
    for b in range(batch):
        for axis in range(2):
            kt = spec.tracking_gain[axis] if spec.tracking_gain else ki[b][axis] / kp[b][axis]
            integral = derivative = previous = 0.0
            for k in range(ticks):
                clamp = spec.secant_elevation_limit
                s = 1.0 / math.cos(min(max(elevation[b, k], -clamp), clamp)) if axis == 0 else 1.0
                error = command[b, k, axis] - rate[b, k, axis]
                x = error if spec.derivative_on == "error" else -rate[b, k, axis]
                derivative = tau[axis] / (tau[axis] + dt) * derivative + kd[axis] / (
                    tau[axis] + dt
                ) * (x - previous)
                previous = x
                v = kp[b][axis] * error + integral + derivative + feedforward[b, k, axis] / s
                u = min(max(v, -limit[axis] / s), limit[axis] / s)
                if spec.anti_windup == "back_calculation":
                    integral += dt * (ki[b][axis] * error + kt * (u - v))
                elif spec.anti_windup == "none" or not (u != v and error * v > 0):
                    integral += dt * ki[b][axis] * error
                out[b, k, axis] = s * u
    return out


@pytest.mark.parametrize(
    "options",
    [
        {"anti_windup": "back_calculation"},
        {"anti_windup": "conditional"},
        {"anti_windup": "none"},
        {"anti_windup": "back_calculation", "tracking_gain": 30.0, "kd": 2e-3},
        {"anti_windup": "conditional", "kd": 2e-3, "derivative_on": "error"},
    ],
    ids=lambda o: "-".join(str(v) for v in o.values()),
)
def test_rate_law_matches_a_hand_written_discrete_pid(options):
    """Saturating (L = 0.05 N·m), with the secant, per-gimbal gains and a feed-forward."""
    batch, ticks = 3, 300
    spec = RateControllerSpec(output_limit=0.05, **options)
    rng = np.random.default_rng(1)
    command = 0.5 * np.sin(np.linspace(0, 12, ticks))[None, :, None] + 0.05 * rng.standard_normal(
        (batch, ticks, 2)
    )
    rate = 0.05 * rng.standard_normal((batch, ticks, 2))
    elevation = 1.5 * np.sin(np.linspace(0, 3, ticks))[None] + 0.01 * rng.standard_normal(
        (batch, ticks)
    )
    feedforward = 0.01 * rng.standard_normal((batch, ticks, 2))
    kp = np.array(spec.kp) * (1 + 0.3 * rng.random((batch, 1)))
    ki = np.array(spec.ki) * (1 + 0.3 * rng.random((batch, 1)))
    controller = RateController(spec)
    controller.reset(batch, DT)
    controller.set_gains(kp=kp, ki=ki)
    torque = np.empty((batch, ticks, 2))
    for k in range(ticks):
        encoder = np.stack([np.zeros(batch), elevation[:, k]], axis=1)
        measurement = Measurement(np.zeros(batch), np.zeros((batch, 3)), None, encoder)
        torque[:, k] = controller.step(
            command[:, k], Estimate(rate=rate[:, k]), measurement, feedforward[:, k]
        )
    expected = _reference_pid(spec, kp, ki, command, rate, elevation, feedforward, DT)
    np.testing.assert_allclose(torque, expected, rtol=1e-12, atol=1e-15)
    # the run saturates on both axes, so the anti-windup is exercised
    saturated = np.isclose(np.abs(torque[:, :, 1]), 0.05)
    assert saturated.mean() > 0.2 and not saturated.all()


@pytest.mark.parametrize("delay,source", [(1, "gyro"), (0, "estimate"), (2, "gyro")])
def test_observer_matches_lfilter_of_its_q_filter(delay, source):
    """d̂ = Q·(J s + b) ω̂ − Q·z^(−1−D) u: two lfilter runs of the Tustin coefficients."""
    batch, ticks, order = 2, 400, 3
    spec = DisturbanceObserverSpec(
        bandwidth_hz=(60.0, 90.0), order=order, torque_delay=delay, rate_source=source
    )
    observer = DisturbanceObserver(spec)
    observer.start(batch, DT)
    rng = np.random.default_rng(2)
    omega = rng.standard_normal((batch, ticks, 2))
    torque = 0.1 * rng.standard_normal((batch, ticks, 2))
    estimate = np.empty((batch, ticks, 2))
    for k in range(ticks):
        estimate[:, k] = observer.estimate(omega[:, k])
        observer.record(torque[:, k])
    bu, bw, a = observer_coefficients(
        np.array(spec.bandwidth_hz), observer.inertia, observer.damping, order, DT
    )
    lagged = np.concatenate([np.zeros((batch, 1 + delay, 2)), torque[:, : -1 - delay]], axis=1)
    for axis in range(2):
        expected = signal.lfilter(bw[axis], a[axis], omega[:, :, axis], axis=1) - signal.lfilter(
            bu[axis], a[axis], lagged[:, :, axis], axis=1
        )
        scale = np.abs(expected).max()
        np.testing.assert_allclose(estimate[:, :, axis], expected, rtol=0, atol=1e-12 * scale)


class _Replay:
    """A user's controller (no kernel_state) that outputs a given torque sequence (B, T, 2)."""

    def __init__(self, torques):
        self.torques, self.tick = torques, 0

    def reset(self, batch, dt, indices=None):
        if indices is None:
            self.tick = 0

    def step(self, command, estimate, measurement):
        self.tick += 1
        return self.torques[:, self.tick - 1]


def test_shaping_chain_matches_sosfilt():
    """The chain of biquads on any inner controller's torque is scipy's sosfilt of its
    sections (b, a), per gimbal and axis, from rest."""
    batch, ticks = 2, 500
    torques = np.random.default_rng(3).standard_normal((batch, ticks, 2))
    shaping = TorqueShaping(_Replay(torques), [ShapingSection(**s) for s in SECTIONS])
    shaping.reset(batch, DT)
    assert shaping.kernel_state() is None  # around a user's controller: not compiled
    rate = Estimate(rate=np.zeros((batch, 2)))
    shaped = np.stack([shaping.step(None, rate, None) for _ in range(ticks)], axis=1)
    values = [
        {k: np.array(v) for k, v in asdict(s).items() if k != "type" and v is not None}
        for s in shaping.sections
    ]
    b_z, a_z = discretize(shaping.sections, values, batch, DT)
    for b in range(batch):
        for axis in range(2):
            sos = np.hstack([b_z[b, axis], a_z[b, axis]])
            expected = signal.sosfilt(sos, torques[b, :, axis])
            np.testing.assert_allclose(shaped[b, :, axis], expected, rtol=1e-12, atol=1e-12)


def _inputs(rng, batch, ticks):
    return (
        0.3 * rng.standard_normal((ticks, batch, 2)),
        0.2 * rng.standard_normal((ticks, batch, 2)),
        0.2 * rng.standard_normal((ticks, batch, 3)),
        np.cumsum(1e-3 * rng.standard_normal((ticks, batch, 2)), axis=0),
    )


SCRATCH = ("inner_command", "corrected")
"""Fields that are only room for the compiled composition's intermediate values."""


def _arrays(state):
    """Every array of a (nested) kernel state but the scratch ones, in order."""
    for name, value in zip(state._fields, state, strict=True):
        if isinstance(value, tuple):
            yield from _arrays(value)
        elif isinstance(value, np.ndarray) and name not in SCRATCH:
            yield value


@pytest.mark.parametrize(
    "table",
    [
        "pi",
        {"type": "pi_dob", "dob": {"rate_source": "estimate", "torque_delay": 0}},
        FULL_CHAIN,
    ],
    ids=["pi", "pi_dob-estimate", "full-chain"],
)
def test_composed_row_kernel_equals_the_controllers_step(table):
    """controller_row on kernel_state() (the fast path's entry) and controller_restart_row
    give the step's and the partial reset's numbers, bit for bit, and the same state."""
    batch, ticks, restart_at, rows = 3, 60, 25, np.array([0, 2])
    command, rate, gyro, encoder = _inputs(np.random.default_rng(4), batch, ticks)
    general, compiled = make_controller(table), make_controller(table)
    general.reset(batch, DT)
    compiled.reset(batch, DT)
    state = compiled.kernel_state()
    for k in range(ticks):
        if k == restart_at:
            general.reset(batch, DT, indices=rows)
            for row in rows:
                controller_restart_row(state, row)
        measurement = Measurement(np.zeros(batch), gyro[k], None, encoder[k])
        expected = general.step(command[k], Estimate(rate=rate[k]), measurement)
        torque = np.empty((batch, 2))
        assert controller_rows(state, command[k], rate[k], gyro[k], encoder[k], torque) == OK
        np.testing.assert_array_equal(torque, expected)
    for mine, theirs in zip(_arrays(state), _arrays(general.kernel_state()), strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_a_nonfinite_input_stops_the_row_kernel_before_any_change():
    """NaN in an input the chain reads: NONFINITE_CONTROLLER_INPUT and no state changed."""
    controller = make_controller(FULL_CHAIN)
    controller.reset(1, DT)
    state = controller.kernel_state()
    command, rate, gyro, encoder = (x[0, 0] for x in _inputs(np.random.default_rng(5), 1, 1))
    for name, array in (("command", command), ("gyro", gyro), ("encoder", encoder)):
        bad = array.copy()
        bad[-1] = np.nan
        given = {"command": command, "gyro": gyro, "encoder": encoder, name: bad}
        before = [a.copy() for a in _arrays(state)]
        torque = np.zeros(2)
        status = controller_row(
            state, 0, given["command"], rate, given["gyro"], given["encoder"], torque
        )
        assert status == NONFINITE_CONTROLLER_INPUT, name
        for now, then in zip(_arrays(state), before, strict=True):
            np.testing.assert_array_equal(now, then)


def test_wrappers_have_no_kernel_state_around_a_users_controller():
    pointing = PointingController(_Replay(np.zeros((1, 1, 2))))
    pointing.reset(1, DT)
    assert pointing.kernel_state() is None


def test_the_full_chain_keeps_the_stage_contract():
    """Batch B equals B batch-1 runs bit for bit, with partial resets, shaping included."""
    check_controller(lambda: make_controller(FULL_CHAIN), batch=4, ticks=60)
