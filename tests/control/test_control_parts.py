"""Every shipped controller composition: the stage contract, the tuning contract's round
trip through its TOML table, the observer's discretization and the table's refusals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.control import (
    CONTROLLER_TYPES,
    ControllerSpec,
    DisturbanceObserver,
    DisturbanceObserverSpec,
    FrictionFeedforward,
    FrictionFeedforwardSpec,
    make_controller,
    observer_coefficients,
)
from gimbal_sim.signals import Estimate, Measurement
from gimbal_sim.testing import check_controller
from gimbal_sim.tunable import TunableStage
from gimbal_sim.validation import SpecError

DT = 1e-3
WRAPPED = {"pointing": {"kp": 20.0, "ki": 40.0}, "calibration": {"duration": 0.01}}
TABLES = [
    *({"type": name} for name in CONTROLLER_TYPES),
    {"type": "pi", **WRAPPED},
    {"type": "pid_dob_ff", **WRAPPED, "dob": {"bandwidth_hz": [60.0, 90.0], "order": 3}},
    {"type": "pi_dob", "dob": {"rate_source": "estimate", "torque_delay": 0}},
]


def _name(table):
    return "+".join(k if k != "type" else table["type"] for k in table)


@pytest.mark.parametrize("table", TABLES, ids=_name)
def test_every_controller_keeps_the_stage_contract(table):
    """Batch B equals B batch-1 runs bit for bit, with partial resets on the way."""
    check_controller(lambda: make_controller(table), ticks=80)


def _measurement(batch, rng):
    return Measurement(
        time=np.zeros(batch),
        gyro=0.02 * rng.standard_normal((batch, 3)),
        accel_pairs=np.zeros((batch, 2, 2)),
        encoder=0.1 * rng.standard_normal((batch, 2)),
    )


@pytest.mark.parametrize("table", TABLES, ids=_name)
def test_tunable_parameters_round_trip_through_the_toml_table(table):
    """Gimbal 1 of a batch given tuned values runs as the controller its tuned table builds."""
    controller = make_controller(table)
    assert isinstance(controller, TunableStage)
    space = controller.tunable_parameters()
    parts = [k for k in ("dob", "friction", "pointing") if k in table or k in table["type"]]
    for part in parts:
        prefix = "friction" if part == "friction" else part
        assert any(name.startswith(f"{prefix}_") for name in space), (part, list(space))
    # every parameter moved to 0.9 of its way up (within the bounds, off its value)
    tuned = {name: float(t.from_unit(0.9)) for name, t in space.items()}
    controller.reset(2, DT)
    controller.set_parameters({name: [t.value, tuned[name]] for name, t in space.items()})
    rebuilt = make_controller(controller.tuned_table(tuned))
    rebuilt.reset(1, DT)
    rng = np.random.default_rng(5)
    for _ in range(60):
        m = _measurement(2, rng)
        command, rate = 0.05 * rng.standard_normal((2, 2)), 0.03 * rng.standard_normal((2, 2))
        both = controller.step(command, Estimate(rate=rate), m)
        one = Measurement(*(getattr(m, f)[1:] for f in ("time", "gyro", "accel_pairs", "encoder")))
        alone = rebuilt.step(command[1:], Estimate(rate=rate[1:]), one)
        np.testing.assert_array_equal(both[1:], alone)
    with pytest.raises(SpecError, match="unknown parameter"):
        controller.set_parameters({"gain": [1.0, 1.0]})
    name = next(iter(space))
    with pytest.raises(SpecError, match="outside its bounds"):
        controller.set_parameters({name: [space[name].high * 2] * 2})


def test_observer_coefficients_are_scipys_bilinear_transform():
    j, b, f, order = 2.9e-3, 3e-3, 70.0, 3
    torque, rate, den = observer_coefficients(np.array(f), np.array(j), np.array(b), order, DT)
    tau = 1 / (2 * np.pi * f)
    q = np.poly1d([tau, 1.0]) ** order
    for numerator, got in (([1.0], torque), (np.polymul([j, b], [1.0]), rate)):
        num, a, _ = signal.cont2discrete((numerator, q.coeffs), DT, method="bilinear")
        np.testing.assert_allclose(got, np.ravel(num) / a[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(den, a / a[0], rtol=1e-12)


def test_observer_recovers_a_constant_disturbance_of_a_nominal_axis():
    """On the exact nominal plant J ω̇ + b ω = τ + d (sampled as the loop samples it), with
    random torques, d̂ → d: the observer's DC gain is exact."""
    j, b, d = np.array([1.1e-2, 2.9e-3]), np.array([5e-3, 3e-3]), np.array([0.02, -0.04])
    observer = DisturbanceObserver(DisturbanceObserverSpec(), inertia=j, damping=b)
    observer.start(1, DT)
    rng = np.random.default_rng(0)
    rate, torques = np.zeros(2), [np.zeros(2), np.zeros(2)]
    for _ in range(400):
        estimate = observer.estimate(rate[None])[0]
        torque = 0.01 * rng.standard_normal(2)
        observer.record(torque[None])
        # the rate measured next tick comes from the torque commanded the tick before
        rate = rate + DT * (torques[0] + d - b * rate) / j
        torques = [torques[1], torque]
    np.testing.assert_allclose(estimate, d, rtol=0.02)


def test_friction_feedforward_is_the_smooth_friction_model():
    spec = FrictionFeedforwardSpec(coulomb=0.02, viscous=3e-3, smoothing_rate=0.05, lead_time=0)
    feedforward = FrictionFeedforward(spec)
    feedforward.start(1, DT)
    rate = np.array([0.3, -0.01])  # rad/s, joint rates
    assert (feedforward.torque(np.zeros((1, 2))) == 0).all()  # the first tick: at rest
    torque = feedforward.torque(DT * rate[None])[0]
    np.testing.assert_allclose(torque, 0.02 * np.tanh(rate / 0.05) + 3e-3 * rate, rtol=1e-9)


def test_context_design_values_and_their_precedence():
    inertia, friction, damping = np.array([0.02, 0.004]), np.array([0.05, 0.01]), np.array([0, 0])
    controller = make_controller("pi_dob_ff", inertia=inertia, friction=friction, damping=damping)
    np.testing.assert_array_equal(controller.observer.inertia, inertia)
    assert controller.tunable_parameters()["friction_coulomb_azimuth"].value == 0.05
    given = make_controller({"type": "pi_dob", "dob": {"inertia": 0.01}}, inertia=inertia)
    np.testing.assert_array_equal(given.observer.inertia, [0.01, 0.01])
    shipped = make_controller("pi_dob")
    np.testing.assert_allclose(shipped.observer.inertia, [1.109e-2, 2.89e-3])


def test_named_types_and_tables():
    assert list(CONTROLLER_TYPES)[:2] == ["pi", "pid"]
    spec = CONTROLLER_TYPES["pi_dob_ff"]
    assert isinstance(spec, ControllerSpec) and spec.type == "pi_dob_ff"
    controller = make_controller(
        {"type": "pi_dob", "kp": [1.0, 0.3], "dob": {"bandwidth_hz": 50}, "pointing": {"kp": 9}}
    )
    assert controller.spec.kp == (9.0, 9.0)  # the pointing loop's
    assert controller.inner.spec.kp == (1.0, 0.3)
    assert controller.inner.observer.spec.bandwidth_hz == (50.0, 50.0)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"type": "pi", "dob": {}}, r"dob table given for type = 'pi', which has none"),
        ({"type": "pi_dob", "friction": {}}, r"use a type with _ff"),
        ({"type": "pi_dob", "kd": 1e-3}, r"kd given for type = 'pi_dob'.*'pid_dob'"),
        ({"type": "pi_dob", "dob": {"order": 1}}, r"order = 1"),
        ({"type": "pi_dob", "dob": {"bandwidth_hz": -5}}, r"bandwidth_hz .* not positive"),
        ({"type": "pi_dob", "dob": {"rate_source": "kalman"}}, r"rate_source = 'kalman'"),
        ({"type": "pi_dob", "dob": {"gain": 1}}, r"unknown key\(s\) gain"),
        ({"type": "pi_ff", "friction": {"smoothing_rate": 0}}, r"smoothing_rate = 0"),
        ({"type": "pi_ff", "friction": {"coulomb": -1}}, r"coulomb = -1 is below 0"),
        ({"type": "pi", "pointing": {"kp": -1}}, r"kp = -1 is below 0"),
        ({"type": "pi", "pointing": 3}, r"pointing = 3 is not a table"),
        ({"type": "pi", "calibration": {"duration": 0}}, r"duration = 0.0 is not positive"),
        ({"type": "pi", "calibration": {"axes": ["roll"]}}, r"axes = 'roll' is not recognised"),
    ],
)
def test_bad_tables_are_refused_with_key_and_value(table, message):
    with pytest.raises(SpecError, match=message):
        make_controller(table)


def test_observer_bandwidth_must_stay_below_nyquist():
    controller = make_controller({"type": "pi_dob", "dob": {"bandwidth_hz": 600}})
    with pytest.raises(SpecError, match="below the Nyquist rate 500 Hz"):
        controller.reset(1, DT)
