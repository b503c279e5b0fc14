"""Rate controller: scipy.signal reference response, anti-windup bounds, secant
compensation, partial reset, batch independence and bad input."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.control import (
    CONTROLLER_TYPES,
    NonFiniteInputError,
    RateController,
    RateControllerSpec,
    make_controller,
)
from gimbal_sim.signals import Estimate, Measurement
from gimbal_sim.stages import Controller
from gimbal_sim.validation import SpecError

DT = 1e-3


def _measurement(elevation):
    elevation = np.asarray(elevation, dtype=float)
    batch = elevation.size
    return Measurement(
        time=np.zeros(batch),
        gyro=np.zeros((batch, 3)),
        accel_pairs=np.zeros((batch, 2, 2)),
        encoder=np.column_stack([np.zeros(batch), elevation]),
    )


def _run(controller, commands, rates, elevations):
    """Torques for input sequences shaped (steps, B, 2), (steps, B, 2), (steps, B)."""
    return np.array(
        [
            controller.step(c, Estimate(rate=r), _measurement(e))
            for c, r, e in zip(commands, rates, elevations, strict=True)
        ]
    )


def _lfilter_continuous(numerator, denominator, method, x):
    """scipy: discretize a continuous transfer function with ``method`` and filter ``x``."""
    num, den, _ = signal.cont2discrete((numerator, denominator), DT, method=method)
    return signal.lfilter(np.ravel(num), den, x)


@pytest.mark.parametrize("derivative_on", ["error", "measurement"])
def test_unsaturated_response_matches_scipy_discretization(derivative_on):
    """u = kp e + [ki/s]_forward-Euler e + [kd s/(τs+1)]_backward-Euler x, per axis, to 1e-12."""
    spec = RateControllerSpec(
        kp=(0.7, 0.4),
        ki=(12.0, 30.0),
        kd=(2e-3, 5e-4),
        derivative_time_constant=(2e-3, 5e-3),
        derivative_on=derivative_on,
        output_limit=1e6,
        secant_compensation=False,
    )
    controller = RateController(spec)
    controller.reset(1, DT)
    rng = np.random.default_rng(0)
    steps = 2000
    commands = rng.normal(0, 1, (steps, 1, 2))
    rates = rng.normal(0, 1, (steps, 1, 2))
    torque = _run(controller, commands, rates, np.zeros((steps, 1)))[:, 0]
    for axis in range(2):
        e = commands[:, 0, axis] - rates[:, 0, axis]
        x = e if derivative_on == "error" else -rates[:, 0, axis]
        expected = (
            spec.kp[axis] * e
            + _lfilter_continuous([spec.ki[axis]], [1, 0], "euler", e)
            + _lfilter_continuous(
                [spec.kd[axis], 0], [spec.derivative_time_constant[axis], 1], "backward_diff", x
            )
        )
        np.testing.assert_allclose(torque[:, axis], expected, rtol=0, atol=1e-12)


def _first_unsaturated(torque, limit):
    below = np.flatnonzero(torque < limit)
    return int(below[0]) if below.size else None


@pytest.mark.parametrize("anti_windup", ["back_calculation", "conditional", "none"])
def test_integrator_does_not_wind_up_under_saturation(anti_windup):
    """PI, L = 1 N·m: error e₀ = 5 rad/s for 2 s (saturated throughout), then −e₁ = −1.

    While saturated high after the flip, v = −kp e₁ + I > L, and each step lowers
    I by at least T·ki·e₁, so the output is back inside the limit within
    (I_max − L − kp e₁)/(T ki e₁) + 1 steps, I_max being the integral at the flip:

    - back-calculation: I → I* = L − kp e₀ + ki e₀/kₜ = 8.5 monotonically (T kₜ < 1),
      so ≤ 701 steps;
    - conditional: I is frozen at 0 from the first (saturated) step: exit at once;
    - none: I = ki e₀ T₁ = 100 exactly, exit after (100 − 1.5)/0.01 = 9850 steps.
    """
    kp, ki, kt, limit, e0, e1 = 0.5, 10.0, 5.0, 1.0, 5.0, 1.0
    controller = make_controller(
        {
            "type": "pi",
            "kp": kp,
            "ki": ki,
            "tracking_gain": kt,
            "output_limit": limit,
            "anti_windup": anti_windup,
            "secant_compensation": False,
        }
    )
    controller.reset(1, DT)
    saturated_steps, recovery_steps = 2000, 10500
    steps = saturated_steps + recovery_steps
    commands = np.full((steps, 1, 2), e0)
    commands[saturated_steps:] = -e1
    torque = _run(controller, commands, np.zeros((steps, 1, 2)), np.zeros((steps, 1)))[:, 0, 1]
    np.testing.assert_array_equal(torque[:saturated_steps], limit)
    exit_step = _first_unsaturated(torque[saturated_steps:], limit)
    integral_at_flip = {
        "back_calculation": limit - kp * e0 + ki * e0 / kt,
        "conditional": 0.0,
        "none": ki * e0 * saturated_steps * DT,
    }[anti_windup]
    bound = max(0.0, (integral_at_flip - limit - kp * e1) / (DT * ki * e1)) + 1
    assert exit_step is not None and exit_step <= bound
    if anti_windup == "none":
        assert exit_step >= bound - 2  # the plain integrator needs the full 9.85 s
    else:
        assert 10 * exit_step < 9850  # an order of magnitude faster than no anti-windup


def test_secant_compensation_of_the_azimuth_torque():
    kp, limit = 0.5, 1.0
    elevation_deg = np.array([-85.0, -30.0, 0.0, 45.0, 79.0, 80.0, 89.0])
    batch = elevation_deg.size
    error = np.tile([0.2, 0.3], (batch, 1))
    clamped = np.minimum(np.abs(elevation_deg), 80.0)
    for compensate in (True, False):
        controller = make_controller(
            {
                "type": "pi",
                "kp": kp,
                "ki": 0.0,
                "output_limit": limit,
                "secant_compensation": compensate,
            }
        )
        controller.reset(batch, DT)
        torque = controller.step(
            error, Estimate(rate=np.zeros((batch, 2))), _measurement(np.radians(elevation_deg))
        )
        gain = 1 / np.cos(np.radians(clamped)) if compensate else np.ones(batch)
        np.testing.assert_allclose(torque[:, 0], kp * 0.2 * gain, rtol=1e-14)
        np.testing.assert_allclose(torque[:, 1], kp * 0.3, rtol=1e-15)
    # the limit applies to the delivered torque, not to the uncompensated one
    controller = make_controller({"type": "pi", "kp": kp, "ki": 0.0, "output_limit": limit})
    controller.reset(2, DT)
    torque = controller.step(
        np.array([[1.5, 0.0], [-1.5, 0.0]]),
        Estimate(rate=np.zeros((2, 2))),
        _measurement(np.radians([60, 60])),
    )
    np.testing.assert_array_equal(torque[:, 0], [limit, -limit])  # kp·e·sec = 1.5 > 1


def _random_inputs(steps, batch, seed):
    rng = np.random.default_rng(seed)
    commands = rng.normal(0, 3, (steps, batch, 2))  # often saturating
    rates = rng.normal(0, 1, (steps, batch, 2))
    elevations = rng.uniform(-1.5, 1.5, (steps, batch))
    return commands, rates, elevations


SPECS = {
    "pid_back_calculation": {"type": "pid", "kp": [0.5, 0.3], "kd": [1e-3, 2e-3]},
    "pi_conditional": {"type": "pi", "anti_windup": "conditional", "output_limit": [0.8, 1.2]},
}


@pytest.mark.parametrize("name", sorted(SPECS))
def test_batch_equals_independent_single_runs(name):
    commands, rates, elevations = _random_inputs(300, 4, seed=1)
    batched = make_controller(SPECS[name])
    batched.reset(4, DT)
    together = _run(batched, commands, rates, elevations)
    for b in range(4):
        single = make_controller(SPECS[name])
        single.reset(1, DT)
        alone = _run(single, commands[:, b : b + 1], rates[:, b : b + 1], elevations[:, b : b + 1])
        np.testing.assert_allclose(together[:, b : b + 1], alone, rtol=1e-15, atol=0)
    limit = np.array(batched.spec.output_limit)
    assert np.all(
        np.any(np.isclose(np.abs(together), limit, rtol=1e-12), axis=(0, 1))
    )  # saturated


@pytest.mark.parametrize("name", sorted(SPECS))
def test_partial_reset_restarts_only_the_chosen_elements(name):
    commands, rates, elevations = _random_inputs(200, 3, seed=2)
    batched = make_controller(SPECS[name])
    batched.reset(3, DT)
    first = _run(batched, commands[:100], rates[:100], elevations[:100])
    batched.reset(3, DT, indices=np.array([1]))
    second = _run(batched, commands[100:], rates[100:], elevations[100:])
    together = np.concatenate([first, second])
    for b in (0, 2):  # never reset: one uninterrupted run
        single = make_controller(SPECS[name])
        single.reset(1, DT)
        alone = _run(single, commands[:, b : b + 1], rates[:, b : b + 1], elevations[:, b : b + 1])
        np.testing.assert_allclose(together[:, b : b + 1], alone, rtol=1e-15, atol=0)
    fresh = make_controller(SPECS[name])  # element 1 starts from rest at step 100
    fresh.reset(1, DT)
    alone = _run(fresh, commands[100:, 1:2], rates[100:, 1:2], elevations[100:, 1:2])
    np.testing.assert_allclose(second[:, 1:2], alone, rtol=1e-15, atol=0)
    uninterrupted = make_controller(SPECS[name])
    uninterrupted.reset(1, DT)
    continued = _run(uninterrupted, commands[:, 1:2], rates[:, 1:2], elevations[:, 1:2])
    assert np.any(continued[100:] != second[:, 1:2])  # the reset did change element 1


def test_named_and_toml_controllers():
    table = tomllib.loads(
        """
        type = "pid"
        kp = [0.4, 0.8]
        ki = 12
        derivative_on = "error"
        secant_elevation_limit_deg = 75
        """
    )
    controller = make_controller(table)
    spec = controller.spec
    assert spec.kp == (0.4, 0.8) and spec.ki == (12.0, 12.0)
    assert spec.kd == CONTROLLER_TYPES["pid"].kd  # not given: the named default stays
    assert spec.secant_elevation_limit == pytest.approx(math.radians(75), rel=1e-15)
    assert make_controller("pi").spec.kd == (0.0, 0.0)
    assert isinstance(controller, Controller) and isinstance(make_controller("pi"), Controller)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ("pd", r"controller = 'pd' is not recognised; allowed: 'pi', 'pid'"),
        ({"type": "lqr"}, r"controller type = 'lqr' is not recognised; allowed: 'pi', 'pid'"),
        ({"type": "pi", "kp": -1}, r"kp = -1 is negative"),
        ({"type": "pi", "ki": [1, float("nan")]}, r"ki = nan is not finite"),
        ({"type": "pi", "kp": [1, 2, 3]}, r"kp = \[1, 2, 3\] has 3 entries"),
        ({"type": "pi", "kp": "high"}, r"kp = 'high' is not a number"),
        ({"type": "pi", "output_limit": 0}, r"output_limit = \(0.0, 0.0\) is not positive"),
        ({"type": "pi", "output_limit": [1, -2]}, r"output_limit = \[1, -2\] is negative"),
        ({"type": "pi", "tracking_gain": -3}, r"tracking_gain = \(-3.0, -3.0\) is not positive"),
        ({"type": "pi", "kp": 0, "ki": 1}, r"tracking_gain = None takes ki/kp"),
        ({"type": "pi", "anti_windup": "clamp"}, r"anti_windup = 'clamp' is not recognised"),
        ({"type": "pid", "derivative_on": "rate"}, r"derivative_on = 'rate' is not recognised"),
        (
            {"type": "pid", "derivative_time_constant": -1e-3},
            r"derivative_time_constant = -0.001 is negative",
        ),
        ({"type": "pi", "kd": 1e-3}, r"kd given for type = 'pi'"),
        (
            {"type": "pi", "secant_elevation_limit_deg": 90},
            r"secant_elevation_limit_deg = 90.0 is outside the allowed range \(0, 90\)",
        ),
        (
            {"type": "pi", "secant_elevation_limit": 2.0},
            r"secant_elevation_limit = 2.0 is outside the allowed range",
        ),
        ({"type": "pi", "secant_compensation": "yes"}, r"secant_compensation = 'yes' is not a"),
        ({"type": "pi", "gain": 1}, r"unknown key\(s\) gain for RateControllerSpec"),
        (42, r"controller = 42 is not a name"),
    ],
)
def test_bad_specs_are_refused_with_key_and_value(config, message):
    with pytest.raises(SpecError, match=message):
        make_controller(config)


def test_bad_steps_and_resets_are_refused():
    controller = make_controller("pid")
    with pytest.raises(RuntimeError, match="before reset"):
        controller.step(np.zeros((1, 2)), Estimate(rate=np.zeros((1, 2))), _measurement([0.0]))
    controller.reset(3, DT)
    good_rate = Estimate(rate=np.zeros((3, 2)))
    command = np.zeros((3, 2))
    command[2, 0] = np.nan
    with pytest.raises(
        NonFiniteInputError, match=r"command holds non-finite values at batch element\(s\) \[2\]"
    ):
        controller.step(command, good_rate, _measurement([0.0, 0.0, 0.0]))
    rate = np.zeros((3, 2))
    rate[[0, 1], 1] = np.inf
    with pytest.raises(NonFiniteInputError, match=r"estimate.rate .* \[0, 1\] \(first: inf\)"):
        controller.step(np.zeros((3, 2)), Estimate(rate=rate), _measurement([0.0, 0.0, 0.0]))
    with pytest.raises(NonFiniteInputError, match=r"measurement.encoder .* \[1\]"):
        controller.step(np.zeros((3, 2)), good_rate, _measurement([0.0, np.nan, 0.0]))
    with pytest.raises(SpecError, match=r"command has shape \(2, 2\); expected \(3, 2\)"):
        controller.step(np.zeros((2, 2)), good_rate, _measurement([0.0, 0.0, 0.0]))
    with pytest.raises(SpecError, match=r"partial reset with batch = 3, dt = 0.002"):
        controller.reset(3, 2e-3, indices=np.array([0]))
    with pytest.raises(SpecError, match=r"dt = -0.001 is not positive"):
        controller.reset(3, -1e-3)
    with pytest.raises(SpecError, match=r"indices = .* distinct batch indices in \[0, 2\]"):
        controller.reset(3, DT, indices=np.array([3]))
    stiff = make_controller({"type": "pi", "tracking_gain": 2000.0})
    with pytest.raises(SpecError, match=r"kt·dt > 1"):
        stiff.reset(1, DT)


def test_per_gimbal_gains_equal_controllers_built_with_those_gains():
    """A population of gains in one batch: gimbal i with set_gains(kp[i], ki[i]) runs as a
    single controller whose spec has those gains."""
    kp = np.array([[1.0, 0.3], [2.0, 0.5], [0.5, 0.1]])
    ki = np.array([[20.0, 5.0], [40.0, 9.0], [8.0, 2.0]])
    rng = np.random.default_rng(3)
    command = 0.05 * rng.standard_normal((200, 3, 2))
    rate = 0.05 * rng.standard_normal((200, 3, 2))
    batched = RateController(RateControllerSpec())
    batched.reset(3, DT)
    batched.set_gains(kp=kp, ki=ki)
    singles = [
        RateController(RateControllerSpec(kp=tuple(p), ki=tuple(i)))
        for p, i in zip(kp, ki, strict=True)
    ]
    for single in singles:
        single.reset(1, DT)
    for k in range(200):
        encoder = np.zeros((3, 2))
        m = Measurement(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 2, 2)), encoder)
        together = batched.step(command[k], Estimate(rate=rate[k]), m)
        for b, single in enumerate(singles):
            mb = Measurement(
                np.zeros(1), np.zeros((1, 3)), np.zeros((1, 2, 2)), encoder[b : b + 1]
            )
            alone = single.step(command[k, b : b + 1], Estimate(rate=rate[k, b : b + 1]), mb)
            np.testing.assert_array_equal(together[b : b + 1], alone)
    with pytest.raises(SpecError, match="kp holds negative"):
        batched.set_gains(kp=-kp)


def test_tunable_parameters_round_trip_through_set_parameters_and_the_toml_table():
    controller = make_controller("pid")
    space = controller.tunable_parameters()
    assert set(space) == {f"{g}_{a}" for g in ("kp", "ki", "kd") for a in ("azimuth", "elevation")}
    t = space["kp_elevation"]
    assert t.low == pytest.approx(t.value / 10) and t.high == pytest.approx(t.value * 10)
    assert t.from_unit(t.to_unit(0.3)) == pytest.approx(0.3)
    controller.reset(2, DT)
    controller.set_parameters({"kp_elevation": [0.2, 0.9]})
    table = controller.tuned_table({"kp_elevation": 0.9})
    rebuilt = make_controller(table)
    rebuilt.reset(1, DT)
    m = Measurement(np.zeros(2), np.zeros((2, 3)), np.zeros((2, 2, 2)), np.zeros((2, 2)))
    one = Measurement(np.zeros(1), np.zeros((1, 3)), np.zeros((1, 2, 2)), np.zeros((1, 2)))
    command = np.array([[0.01, 0.02], [0.01, 0.02]])
    both = controller.step(command, Estimate(rate=np.zeros((2, 2))), m)
    alone = rebuilt.step(command[1:], Estimate(rate=np.zeros((1, 2))), one)
    np.testing.assert_array_equal(both[1:], alone)
    with pytest.raises(SpecError, match="outside its bounds"):
        controller.set_parameters({"kp_elevation": [100.0, 0.5]})
    with pytest.raises(SpecError, match="unknown parameter"):
        controller.set_parameters({"gain": [1.0, 1.0]})
