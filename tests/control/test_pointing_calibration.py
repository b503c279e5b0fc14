"""The pointing loop against its predicted step response and on Sway; the zero-rate
calibration against the averaging's ARW-limited accuracy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.control import make_controller
from gimbal_sim.filters.passthrough import PassThrough
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant
from gimbal_sim.profiles import make_profile
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.sensors import SensorSuite, load_preset
from gimbal_sim.signals import CARRIER_CHANNELS, GYRO_COMPONENT
from gimbal_sim.units import DEG

DT = 1e-3
LINEAR = GimbalParameters(friction=0.0, imbalance=(0.0, 0.0, 0.0), cable_stiffness=0.0)


def _loop(controller, sensors, parameters=LINEAR):
    plant = GimbalPlant(parameters=parameters)
    return ClosedLoop(
        plant,
        SensorSuite(sensors, 1.0 / plant.timestep),
        PassThrough(),
        controller,
        make_profile([], CARRIER_CHANNELS),
    )


def test_pointing_step_follows_the_outer_loop_time_constant():
    """A step Δθ of the pointing reference (a one-tick rate pulse Δθ/T, no rate
    feed-forward): the line of sight reaches 63 % of it in the time the linear model
    predicts, the outer P loop k_θ around the closed inner PI loop
    T_in(s) = (kp s + ki)/(J s² + (kp + b) s + ki), i.e. about 1/k_θ."""
    k_theta, step, onset = 2 * np.pi * 2.0, 0.5 * DEG, 100
    controller = make_controller(
        {"type": "pi", "pointing": {"kp": k_theta, "rate_feedforward": False}}
    )
    loop = _loop(controller, load_preset("ideal"))
    loop.reset(1, np.random.default_rng(0))
    ticks = 600
    angle = np.zeros(ticks)
    for k in range(ticks):
        pulse = np.array([[0.0, step / DT if k == onset else 0.0]])
        tick = loop.step(rate_offset=pulse)
        angle[k] = (angle[k - 1] if k else 0.0) + DT * tick.truth.imu_rate[0, 1]
    reached = (np.flatnonzero(angle[onset:] >= (1 - np.exp(-1)) * step)[0]) * DT

    j, b = loop.plant.effective_inertia[1], loop.plant.damping[1]
    kp, ki = controller.inner.spec.kp[1], controller.inner.spec.ki[1]
    inner = ([kp, ki], [j, kp + b, ki])
    # θ/θ_ref = k_θ T_in / (s + k_θ T_in)
    num = k_theta * np.array(inner[0])
    den = np.polyadd(np.polymul([1.0, 0.0], inner[1]), num)
    time, response = signal.step((num, den), T=np.arange(0, 0.5, 1e-4))
    predicted = time[np.flatnonzero(response >= 1 - np.exp(-1))[0]]
    print(
        f"63 % of the step after {reached * 1e3:.1f} ms; predicted {predicted * 1e3:.1f} ms, "
        f"1/k_θ = {1e3 / k_theta:.1f} ms"
    )
    assert reached == pytest.approx(predicted, rel=0.2)
    assert reached == pytest.approx(1 / k_theta, rel=0.2)
    assert abs(angle[-1] - step) < 0.01 * step


def test_pointing_loop_lowers_the_pointing_error_under_sway():
    """Measured: elevation pointing-error variance 5.9e-3 deg² (PI) → 4.2e-4 deg² (PI +
    pointing, k_θ = 31.4 1/s)."""
    variance = {}
    for name, controller in (("pi", "pi"), ("pointing", {"type": "pi", "pointing": {}})):
        scenario = load_scenario("sway").with_stages(controller=controller)
        record = scenario.build().run(3.0, 1, np.random.default_rng(0))
        variance[name] = loop_metrics(record)["angle_error_variance_rad2"]["elevation"]
    assert variance["pointing"] < 0.2 * variance["pi"]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_zero_rate_calibration_removes_a_constant_gyro_bias(seed):
    """White-noise gyro (N = 1 °/s·√(1 ms)) with a known constant bias, still carrier: the
    offset the calibration removes is the bias within 4σ, σ = N/√T_avg per axis."""
    preset = load_preset("white")
    bias = np.array([0.3, -0.8, 1.5]) * DEG  # rad/s, IMU x, y, z
    sensors = dataclasses.replace(preset, gyro=dataclasses.replace(preset.gyro, bias=bias))
    duration = 0.5
    controller = make_controller({"type": "pi", "calibration": {"duration": duration}})
    # imbalance and friction on: the payload creeps at 0.08 °/s, which the encoders see
    loop = _loop(controller, sensors, GimbalParameters())
    loop.reset(1, np.random.default_rng(seed))
    torques = np.array([loop.step().torque_command[0] for _ in range(round(duration / DT))])
    assert (torques[:-1] == 0).all()  # the loop stays open while the gyro is averaged
    residual = controller.offset[0] - bias[list(GYRO_COMPONENT)]
    sigma = preset.gyro.angle_random_walk / np.sqrt(duration)
    print(f"seed {seed}: residual {residual / sigma} σ")
    assert (np.abs(residual) < 4 * sigma).all()
    assert (np.abs(bias[list(GYRO_COMPONENT)]) > 10 * sigma).all()  # a bias worth removing
    # closed: the line of sight no longer turns at the bias (it would at −bias without)
    true_rate = np.array([loop.step().truth.imu_rate[0, list(GYRO_COMPONENT)] for _ in range(500)])
    assert (np.abs(true_rate.mean(axis=0)) < 0.2 * np.abs(bias[list(GYRO_COMPONENT)])).all()
