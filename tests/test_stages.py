"""The stage contracts and the plug-in path: stages by instance, class and dotted path,
the published contract checks (and that they catch a broken stage), and what a filter
knows being configuration, not truth."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_sim.control import make_controller
from gimbal_sim.filters import (
    FILTERS,
    FusionKalmanFilter,
    FusionKalmanSpec,
    LowPassFilter,
    PassThrough,
    make_filter,
)
from gimbal_sim.plant.gimbal_plant import GimbalParameters
from gimbal_sim.scenario.loader import load_scenario, scenario_from_mapping
from gimbal_sim.signals import NOMINAL_GEOMETRY, Estimate, SensorGeometry
from gimbal_sim.testing import (
    ContractViolation,
    check_controller,
    check_filter,
    synthetic_record,
)
from gimbal_sim.validation import SpecError

DEG = np.pi / 180.0
KALMAN = FusionKalmanSpec(  # the paper's simulation noise; freezes after a few hundred ticks
    gyro_noise=1.0 * DEG,
    acceleration_noise=np.sqrt(5.0) * DEG,
    angle_noise=2e-4,
    gyro_drift_noise=1.0 * DEG,
    accel_drift_noise=10.0 * DEG,
    initial_gyro_drift_std=0.5 * DEG,
    initial_accel_drift_std=1.0 * DEG,
    gain_tolerance=1e-2,
)


def test_nominal_geometry_is_the_shipped_model_s():
    plant_geometry = load_scenario("sway").build().plant.geometry
    np.testing.assert_allclose(plant_geometry.pair_distance, NOMINAL_GEOMETRY.pair_distance)
    assert plant_geometry.gravity == pytest.approx(NOMINAL_GEOMETRY.gravity)


@pytest.mark.parametrize("name", [n for n in FILTERS if n != "kalman"])
def test_shipped_filters_pass_the_published_check(name):
    check_filter(lambda: make_filter(name))


def test_kalman_passes_the_published_check():
    check_filter(lambda: FusionKalmanFilter(KALMAN), ticks=400)


@pytest.mark.parametrize("name", ["pi", "pid"])
def test_shipped_controllers_pass_the_published_check(name):
    check_controller(lambda: make_controller(name))


class BatchMean:
    """Leaks across the batch: every gimbal gets the batch mean."""

    def reset(self, batch, dt, indices=None):
        pass

    def step(self, measurement):
        rate = measurement.gyro[:, [2, 1]]
        return Estimate(rate=np.broadcast_to(np.mean(rate, axis=0), rate.shape).copy())


class Sticky:
    """Sums its input: a NaN stays in the state for ever."""

    def reset(self, batch, dt, indices=None):
        if indices is None:
            self.total = np.zeros((batch, 2))
        else:
            self.total[indices] = 0.0

    def step(self, measurement):
        self.total = self.total + measurement.gyro[:, [2, 1]]
        return Estimate(rate=self.total.copy())


class SharedIntegral:
    """Integrates the error of gimbal 0 into every gimbal's torque."""

    def reset(self, batch, dt, indices=None):
        self.integral = 0.0 if indices is None else self.integral

    def step(self, command, estimate, measurement):
        self.integral += float(command[0, 0] - estimate.rate[0, 0])
        return np.full(command.shape, self.integral)


def test_checks_catch_broken_stages():
    with pytest.raises(ContractViolation, match="batch 16 against 16 runs of batch 1"):
        check_filter(BatchMean, record=synthetic_record(np.random.default_rng(0), 16, 40))
    with pytest.raises(ContractViolation, match="non-finite measurement of gimbal"):
        check_filter(Sticky)
    with pytest.raises(ContractViolation, match="lacks reset, step"):
        check_filter(object)
    with pytest.raises(ContractViolation, match="torque"):
        check_controller(SharedIntegral)


def test_stages_by_instance_class_and_dotted_path():
    scenario = load_scenario("sway")
    assert isinstance(scenario.with_stages(filter=PassThrough()).build().filter, PassThrough)
    assert isinstance(scenario.with_stages(filter=LowPassFilter).build().filter, LowPassFilter)
    by_path = scenario.with_stages(filter="gimbal_sim.filters.lowpass:LowPassFilter").build()
    assert isinstance(by_path.filter, LowPassFilter)
    assert isinstance(make_filter(Sticky), Sticky)
    assert isinstance(make_filter(Sticky()), Sticky)


def test_dotted_path_in_a_scenario_file_beside_its_module(tmp_path, monkeypatch):
    """A module next to the TOML is found whatever the working directory, and the
    table's other keys become constructor arguments."""
    (tmp_path / "beside_stages.py").write_text(
        "import numpy as np\n"
        "class Gain:\n"
        "    def __init__(self, kp=1.0, geometry=None):\n"
        "        self.kp, self.geometry = kp, geometry\n"
        "    def reset(self, batch, dt, indices=None):\n"
        "        pass\n"
        "    def step(self, command, estimate, measurement):\n"
        "        return self.kp * (command - estimate.rate)\n"
    )
    (tmp_path / "mine.toml").write_text(
        '[controller]\ntype = "beside_stages:Gain"\nkp = [0.9, 0.3]\n'
    )
    monkeypatch.chdir("/")
    controller = load_scenario(tmp_path / "mine.toml").build().controller
    assert controller.kp == [0.9, 0.3]
    # the context keyword the constructor names: the scenario's geometry
    np.testing.assert_allclose(controller.geometry.pair_distance, NOMINAL_GEOMETRY.pair_distance)
    with pytest.raises(SpecError, match="beside_stages:Nope"):
        scenario_from_mapping({"filter": {"type": "beside_stages:Nope"}}, "x", tmp_path / "x.toml")
    with pytest.raises(SpecError, match="lacks reset"):
        load_scenario("sway").with_stages(filter="gimbal_sim.units:Unit")


def test_the_plant_owns_the_pair_distance():
    scenario = load_scenario("paper-static")  # paper-sim preset: [pairs] distance_m = 0.05
    moved = scenario_from_mapping(
        {"sensors": {"preset": "paper-sim"}, "plant": {"parameters": {"pair_distance": 0.06}}},
        "moved",
    )
    with pytest.raises(SpecError, match=r"distance_m = 0.05 m.*d = \[0.06, 0.06\]"):
        moved.build()
    scenario.build()  # agreeing distances build


def lock_in_gain(d_scale: float, seed: int) -> tuple[float, float]:
    """Gain of the Kalman α estimate against the true α at the 5 Hz command, and the RMS
    α error, for a filter that assumes d·``d_scale``."""
    scenario = load_scenario("sway").with_stages(
        sensors="adis16470",
        command=[
            {
                "type": "sine",
                "channel": "elevation",
                "amplitude_deg_per_s": 20.0,
                "frequency_hz": 5.0,
            }
        ],
    )
    loop = scenario.build()
    spec = scenario.sensors
    loop.filter = make_filter(
        "kalman",
        gyro=spec.gyro,
        accelerometer=spec.accelerometer,
        geometry=SensorGeometry(NOMINAL_GEOMETRY.pair_distance * d_scale),
    )
    loop.reset(1, np.random.default_rng(seed))
    est, true, time = [], [], []
    for k in range(1400):
        tick = loop.step()
        if k >= 400:  # whole periods after the start
            est.append(tick.estimate.angular_acceleration[0, 1])
            true.append(tick.truth.imu_angular_acceleration[0, 1])
            time.append(tick.truth.time[0])
    est, true = np.array(est), np.array(true)
    ref = np.exp(-2j * np.pi * 5.0 * np.array(time))
    gain = abs(np.mean(est * ref)) / abs(np.mean(true * ref))
    return gain, float(np.sqrt(np.mean((est - true) ** 2)))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_filter_told_a_wrong_pair_distance_runs_and_is_worse(seed):
    """α_acc = (a₊ − a₋)/(2d): a filter assuming d·1.02 scales α by 1/1.02."""
    right_gain, right_error = lock_in_gain(1.0, seed)
    for scale in (1.02, 0.98):
        gain, error = lock_in_gain(scale, seed)
        assert gain / right_gain == pytest.approx(1.0 / scale, rel=5e-3)
        assert error > right_error


def test_plant_parameters_refuse_a_wrong_pair():
    with pytest.raises(SpecError, match="pair_distance"):
        GimbalParameters(pair_distance=(0.05, 0.05, 0.05))
