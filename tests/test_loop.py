"""The closed loop against the linear theory of a rate-stabilized axis, and its bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_sim.analysis.linear import AxisModel
from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.control import RateControllerSpec, make_controller
from gimbal_sim.filters import make_filter
from gimbal_sim.filters.passthrough import PassThrough
from gimbal_sim.loop import (
    ClosedLoop,
    LoopSpec,
    RejectedMeasurementsError,
    RejectedMeasurementsWarning,
)
from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant, SimulationDiverged
from gimbal_sim.profiles import make_profile
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.sensors import SensorSuite, load_preset
from gimbal_sim.signals import CARRIER_CHANNELS
from gimbal_sim.validation import SpecError

LINEAR = GimbalParameters(friction=0.0, imbalance=(0.0, 0.0, 0.0))
SWAY = [{"type": "sine", "channel": "pitch", "amplitude_deg": 2.0, "frequency_hz": 1.0}]


def build(parameters=LINEAR, carrier=SWAY, sensors="ideal", control_rate=1000.0, **plant_kw):
    plant = GimbalPlant(parameters=parameters, **plant_kw)
    return ClosedLoop(
        plant,
        SensorSuite(load_preset(sensors), 1.0 / plant.timestep),
        PassThrough(),
        make_controller("pi"),
        make_profile(carrier, CARRIER_CHANNELS),
        spec=LoopSpec(control_rate=control_rate),
    )


def phasor(signal: np.ndarray, time: np.ndarray, frequency: float) -> complex:
    """Complex amplitude of ``signal`` at ``frequency`` over whole periods (lock-in)."""
    ref = np.exp(-2j * np.pi * frequency * time)
    return 2 * np.mean(signal * ref)


def test_sway_isolation_matches_linear_single_axis_model():
    loop = build()
    record = loop.run(3.0, 1, np.random.default_rng(0))
    a = record.arrays
    keep = a["time"][0] >= 1.0  # two whole periods after the transient
    t = a["time"][0, keep]
    los = phasor(a["true_rate"][0, keep, 1], t, 1.0)  # inertial rate about the elevation axis
    base = phasor(a["carrier_velocity"][0, keep, 4], t, 1.0)  # carrier pitch rate
    simulated = 20 * np.log10(abs(los) / abs(base))

    # the linear single-axis model (gimbal_sim.analysis.linear) with the loop's PI gains
    spec = RateControllerSpec()
    model = AxisModel.of_plant(loop.plant, "elevation")
    predicted = model.isolation_db(spec.kp[1], spec.ki[1], 1.0)[0]

    print(f"isolation at 1 Hz: simulated {simulated:.2f} dB, linear model {predicted:.2f} dB")
    assert simulated < -30.0
    assert simulated == pytest.approx(predicted, abs=1.0)


def test_same_seed_same_run_bit_for_bit():
    carrier = [
        {
            "type": "random_vibration",
            "channel": ["roll", "pitch"],
            "frequency_hz": [1.0, 50.0],
            "psd_deg2_per_s2_per_hz": [1.0, 1.0],
        }
    ]
    runs = [
        build(carrier=carrier, sensors="mpu6050").run(0.2, 2, np.random.default_rng(seed))
        for seed in (5, 5, 6)
    ]
    for name, value in runs[0].arrays.items():
        np.testing.assert_array_equal(value, runs[1].arrays[name], err_msg=name)
    assert not np.array_equal(runs[0].arrays["measured_rate"], runs[2].arrays["measured_rate"])
    assert not np.array_equal(
        runs[0].arrays["carrier_position"], runs[2].arrays["carrier_position"]
    )


def test_partial_reset_leaves_the_other_gimbals_running():
    rng = np.random.default_rng(1)
    reference, interrupted = build(), build()
    reference.reset(2, np.random.default_rng(1))
    interrupted.reset(2, rng)
    for k in range(300):
        if k == 150:
            interrupted.reset(2, rng, indices=np.array([1]), joint_angle=np.array([[0.0, 0.3]]))
        expected, got = reference.step(), interrupted.step()
    np.testing.assert_array_equal(got.truth.imu_rate[0], expected.truth.imu_rate[0])
    assert got.truth.time[1] == pytest.approx(149e-3)
    assert got.truth.time[0] == pytest.approx(299e-3)


def test_control_rate_must_divide_physics_rate():
    with pytest.raises(SpecError, match="control_rate = 300"):
        build(control_rate=300.0)
    loop = build(control_rate=500.0)
    assert loop.substeps == 2 and loop.dt == pytest.approx(2e-3)
    loop.reset(1, np.random.default_rng(0))
    assert loop.step().truth.time[0] == pytest.approx(1e-3)  # the last of two physics steps


def test_torque_mode_applies_the_given_torque():
    loop = build(carrier=[])
    loop.reset(1, np.random.default_rng(0))
    for _ in range(20):
        tick = loop.step(torque=np.array([[0.0, 0.25]]))
    assert tick.truth.motor_torque[0, 1] == pytest.approx(0.25, rel=1e-6)  # lag settled
    with pytest.raises(SpecError, match="torque"):
        loop.step(torque=np.array([[0.0, np.nan]]))


def test_divergence_stops_the_run_with_a_named_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT beside the run
    # A cable spring of 1e6 N·m/rad is integrated explicitly: ωn·dt ≈ 19 ≫ 2.
    loop = build(parameters=GimbalParameters(cable_stiffness=1e6))
    loop.reset(2, np.random.default_rng(0), joint_angle=np.array([[0.0, 0.0], [0.0, 0.1]]))
    with pytest.raises(SimulationDiverged, match=r"gimbal\(s\) \[1\] diverged"):
        for _ in range(1000):
            loop.step()


@pytest.mark.parametrize("name", ["passthrough", "lowpass", "flp", "kalman", "complementary"])
def test_every_filter_runs_in_the_closed_loop(name):
    sensors = load_preset("mpu6050")
    plant = GimbalPlant()
    loop = ClosedLoop(
        plant,
        SensorSuite(sensors, 1.0 / plant.timestep),
        make_filter(name, gyro=sensors.gyro, accelerometer=sensors.accelerometer),
        make_controller("pi"),
        make_profile(SWAY, CARRIER_CHANNELS),
    )
    loop.reset(2, np.random.default_rng(0))
    for _ in range(200):
        tick = loop.step()
    assert np.isfinite(tick.estimate.rate).all() and np.isfinite(tick.torque_command).all()
    assert np.all(np.abs(tick.torque_command) <= 1.0)  # the controller's output limit
    has_drift = tick.estimate.gyro_drift is not None
    assert has_drift == (name == "kalman")  # only the fusion filter estimates the drift


def test_flagged_divergence_freezes_one_gimbal_and_the_others_run_on():
    """A gimbal started at an absurd rate diverges; with on_divergence="flag" the other
    gimbals of the batch run exactly as they do when nothing diverges."""
    start = np.zeros((3, 2))
    wild = start.copy()
    wild[1] = 1e9  # rad/s: MuJoCo flags an unstable acceleration at once
    runs = []
    for joint_rate in (start, wild):
        loop = load_scenario("sway").build(on_divergence="flag")
        loop.reset(3, np.random.default_rng(4), joint_rate=joint_rate)
        runs.append([loop.step() for _ in range(200)])
    assert loop.diverged.tolist() == [False, True, False]
    calm, broken = runs
    for a, b in zip(calm, broken, strict=True):
        np.testing.assert_array_equal(a.truth.imu_rate[[0, 2]], b.truth.imu_rate[[0, 2]])
        np.testing.assert_array_equal(a.torque_command[[0, 2]], b.torque_command[[0, 2]])
    assert np.isnan(broken[-1].truth.imu_rate[1]).all()
    assert (broken[-1].torque_command[1] == 0).all()


class DropSamples:
    """A sensor stage that wraps the real one and loses the gyro on a share of ticks."""

    def __init__(self, inner, share, seed):
        self.inner, self.share, self.seed = inner, share, seed

    def reset(self, batch, rng, indices=None):
        self.inner.reset(batch, rng, indices)
        self.drop = np.random.default_rng(self.seed)

    def step(self, truth):
        m = self.inner.step(truth)
        lost = self.drop.random(m.gyro.shape[0]) < self.share
        m.gyro[lost] = np.nan
        return m


def test_rejected_measurements_are_recorded_counted_and_warned():
    loop = load_scenario("sway").build()
    loop.sensors = DropSamples(loop.sensors, 0.2, seed=1)
    with pytest.warns(RejectedMeasurementsWarning, match="rejected"):
        record = loop.run(0.6, 2, np.random.default_rng(0))
    rejected = record.arrays["rejected"]
    assert rejected.shape == (2, 600) and 0.15 < rejected.mean() < 0.25
    assert loop_metrics(record, settle=0.1)["rejected_measurements"]["count"] == rejected.sum()
    strict = load_scenario("sway").build()
    strict.spec = LoopSpec(on_rejected="raise")
    strict.sensors = DropSamples(strict.sensors, 0.2, seed=1)
    with pytest.raises(RejectedMeasurementsError, match="gimbal"):
        strict.run(0.6, 2, np.random.default_rng(0))


def test_a_refused_step_changes_nothing():
    """Refused torque and rate offsets leave the loop as an untouched twin."""
    loops = [load_scenario("sway").build() for _ in range(2)]
    for loop in loops:
        loop.reset(2, np.random.default_rng(7))
    for bad in ("abc", np.zeros((2, 3)), np.full((2, 2), np.nan), [[1, 2], [3, None]]):
        with pytest.raises(SpecError, match="torque"):
            loops[0].step(torque=bad)
        with pytest.raises(SpecError, match="rate_offset"):
            loops[0].step(rate_offset=bad)
    for _ in range(50):
        a, b = (loop.step() for loop in loops)
        np.testing.assert_array_equal(a.truth.imu_rate, b.truth.imu_rate)
        np.testing.assert_array_equal(a.torque_command, b.torque_command)


def test_run_shorter_than_a_tick_is_refused():
    with pytest.raises(SpecError, match="shorter than one control tick"):
        load_scenario("sway").build().run(1e-5, 1, np.random.default_rng(0))
