"""Disturbance observer and friction feed-forward against what they are for: a torque step
rejected as the linear loop with the Q-filter predicts, and a smaller friction-reversal spike."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.analysis.metrics import axis_signals
from gimbal_sim.control import make_controller
from gimbal_sim.filters.passthrough import PassThrough
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant
from gimbal_sim.profiles import make_profile
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.sensors import SensorSuite, load_preset
from gimbal_sim.signals import CARRIER_CHANNELS

DT = 1e-3
TORQUE = 0.05  # N·m, the disturbance step on the elevation axis
ONSET, TICKS = 200, 600
KP, KI = 0.454, 14.3  # the shipped elevation PI (RateControllerSpec)


def _plant() -> GimbalPlant:
    # friction, imbalance and cable off: a linear axis J ω̇ + b ω = τ + d
    return GimbalPlant(
        parameters=GimbalParameters(friction=0.0, imbalance=(0.0, 0.0, 0.0), cable_stiffness=0.0)
    )


def simulated_step(table: dict) -> np.ndarray:
    """The elevation rate (rad/s) per tick, a constant torque applied from tick ONSET on."""
    plant = _plant()
    loop = ClosedLoop(
        plant,
        SensorSuite(load_preset("ideal"), 1.0 / plant.timestep),
        PassThrough(),
        make_controller(table, inertia=plant.effective_inertia, damping=plant.damping),
        make_profile([], CARRIER_CHANNELS),
    )
    loop.reset(1, np.random.default_rng(0))
    dof = plant.model.joint("elevation").dofadr[0]
    rate = np.empty(TICKS)
    for k in range(TICKS):
        if k == ONSET:  # MuJoCo keeps qfrc_applied from step to step
            plant.data[0].qfrc_applied[dof] = TORQUE
        rate[k] = loop.step().truth.imu_rate[0, 1]
    return rate


class Recursion:
    """y = B(z)/A(z)·x, one sample at a time (direct form I, scipy's coefficients)."""

    def __init__(self, b, a):
        self.b, self.a = np.ravel(b) / a[0], np.asarray(a) / a[0]
        self.x, self.y = np.zeros(len(self.b)), np.zeros(len(self.a) - 1)

    def __call__(self, x):
        self.x = np.r_[x, self.x[:-1]]
        y = self.b @ self.x - self.a[1:] @ self.y
        self.y = np.r_[y, self.y[:-1]]
        return y


def predicted_step(plant: GimbalPlant, bandwidth_hz: float | None) -> np.ndarray:
    """The same experiment on the linear discrete model of the loop.

    MuJoCo's step, per tick k (T = 1 ms): the motor's exact first-order lag
    a_{k+1} = a_k + α(c_k − a_k), α = 1 − e^{−T/τ_m}, acting at once (actearly),
    with c_k the torque the controller commanded the tick before; the damping
    integrated implicitly, ω_{k+1} = ω_k + T(a_{k+1} + d − bω_k)/(J + Tb); the
    controller sees ω_k. The PI is forward-Euler; the observer is
    Q(s) = 1/(τs + 1)², τ = 1/(2π f_q), and Q·(Js + b), each discretized by
    scipy's bilinear transform, with the torque path two ticks behind.
    """
    j, b = plant.effective_inertia[1], plant.damping[1]
    motor = plant.model.actuator("elevation_motor").dynprm[0]
    alpha = 1 - np.exp(-DT / motor)
    observer = None
    if bandwidth_hz is not None:
        tau = 1 / (2 * np.pi * bandwidth_hz)
        q = np.polymul([tau, 1.0], [tau, 1.0])
        torque_path = Recursion(*signal.cont2discrete(([1.0], q), DT, "bilinear")[:2])
        rate_path = Recursion(*signal.cont2discrete(([j, b], q), DT, "bilinear")[:2])
        observer = (torque_path, rate_path)
    motor_torque = rate = integral = 0.0
    commanded = [0.0, 0.0]  # u_{k-1}, u_{k-2}
    out = np.empty(TICKS)
    for k in range(TICKS):
        out[k] = rate
        estimate = 0.0 if observer is None else observer[1](rate) - observer[0](commanded[1])
        u = -KP * rate + integral - estimate
        integral += DT * KI * -rate
        motor_torque += alpha * (commanded[0] - motor_torque)
        disturbance = TORQUE if k >= ONSET else 0.0
        rate += DT * (motor_torque + disturbance - b * rate) / (j + DT * b)
        commanded = [u, commanded[0]]
    return out


def recovery(rate: np.ndarray) -> tuple[float, float]:
    """Peak |rate| after the onset, and the time (s) from the onset until |rate|
    last exceeds 1/e of it."""
    after = np.abs(rate[ONSET:])
    peak = after.max()
    return float(peak), float((np.flatnonzero(after > peak / np.e)[-1] + 1) * DT)


@pytest.mark.parametrize("bandwidth_hz", [30.0, 80.0])
def test_observer_rejects_a_torque_step_as_the_linear_loop_predicts(bandwidth_hz):
    table = {"type": "pi_dob", "dob": {"bandwidth_hz": bandwidth_hz}}
    simulated = simulated_step(table)
    predicted = predicted_step(_plant(), bandwidth_hz)
    (peak, time), (peak_lin, time_lin) = recovery(simulated), recovery(predicted)
    print(
        f"f_q {bandwidth_hz} Hz: recovery {time * 1e3:.0f} ms (linear model {time_lin * 1e3:.0f})"
    )
    assert time == pytest.approx(time_lin, rel=0.2)
    assert peak == pytest.approx(peak_lin, rel=0.05)
    assert abs(simulated[-1]) < 1e-4 * peak  # zero steady-state rate error
    # the PI alone recovers through its integral, several times slower
    pi_peak, pi_time = recovery(simulated_step({"type": "pi"}))
    assert pi_time == pytest.approx(recovery(predicted_step(_plant(), None))[1], rel=0.2)
    assert time < pi_time / 2 and peak < pi_peak


def reversal_peaks(controller: str) -> np.ndarray:
    """Peak |elevation rate error| (rad/s) within 50 ms of each carrier pitch reversal on Sway.

    The pitch sine (1 Hz) turns at t = 0.25 + n/2 s; the friction reverses with it.
    """
    scenario = load_scenario("sway").with_stages(controller=controller)
    signals = axis_signals(scenario.build().run(3.0, 1, np.random.default_rng(0)), settle=0.5)
    time, error = signals["time"][0], signals["rate_error"][0, :, 1]
    return np.array(
        [np.abs(error[np.abs(time - t) < 0.05]).max() for t in np.arange(0.75, 2.9, 0.5)]
    )


def test_friction_feedforward_shrinks_the_reversal_spike_on_sway():
    """Measured: PI 2.98 °/s mean peak, PI + friction feed-forward 2.14 °/s."""
    before, after = reversal_peaks("pi"), reversal_peaks("pi_ff")
    print(
        f"reversal peaks: PI {np.degrees(before).mean():.2f} °/s, PI+FF "
        f"{np.degrees(after).mean():.2f} °/s"
    )
    assert np.degrees(before).min() > 2.5  # the spike the issue describes
    assert after.max() < 0.8 * before.min()
