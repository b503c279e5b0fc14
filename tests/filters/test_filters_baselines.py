"""Low-pass, forward linear prediction, complementary and pass-through filters; the factory;
batch, partial-reset and step/run agreement for every filter."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from filter_cases import DT, kalman_spec
from scipy import signal

from gimbal_sim.filters import (
    FILTERS,
    ComplementaryFilter,
    ComplementarySpec,
    FilterPyAdapter,
    ForwardLinearPredictor,
    ForwardLinearPredictorSpec,
    FusionKalmanFilter,
    LowPassFilter,
    LowPassSpec,
    PassThrough,
    filter_spec,
    make_filter,
    measurement_at,
    stack_estimates,
)
from gimbal_sim.signals import STANDARD_GRAVITY, Measurement
from gimbal_sim.testing import check_filter
from gimbal_sim.validation import SpecError

KALMAN = kalman_spec(1e-2)  # freezes after a few hundred ticks: both paths are exercised


def random_record(rng: np.random.Generator, batch: int, ticks: int) -> Measurement:
    """A plausible record (B, T, ...): gyro around 0.01 rad/s, pairs around −g·sin(0.1)."""
    pairs = -STANDARD_GRAVITY * math.sin(0.1) / 2 + 0.05 * rng.standard_normal(
        (batch, ticks, 2, 2)
    )
    return Measurement(
        time=np.tile(np.arange(ticks) * DT, (batch, 1)),
        gyro=0.01 + 0.02 * rng.standard_normal((batch, ticks, 3)),
        accel_pairs=pairs,
        encoder=np.zeros((batch, ticks, 2)),
    )


def from_rates(rates: np.ndarray, pairs: np.ndarray | None = None) -> Measurement:
    """A record whose axis rates (azimuth → IMU z, elevation → IMU y) are ``rates`` (B, T, 2)."""
    b, t, _ = rates.shape
    gyro = np.zeros((b, t, 3))
    gyro[..., 2], gyro[..., 1] = rates[..., 0], rates[..., 1]
    return Measurement(
        time=np.tile(np.arange(t) * DT, (b, 1)),
        gyro=gyro,
        accel_pairs=np.zeros((b, t, 2, 2)) if pairs is None else pairs,
        encoder=np.zeros((b, t, 2)),
    )


def build(name: str):
    if name == "kalman":
        return FusionKalmanFilter(KALMAN)
    if name == "filterpy":
        return FilterPyAdapter(spec=KALMAN)
    if name == "complementary-rate":
        return ComplementaryFilter(ComplementarySpec(rate_crossover_hz=5.0))
    return make_filter(name)


ALL = [*FILTERS, "complementary-rate", "filterpy"]


# --- low-pass ---------------------------------------------------------------------------


@pytest.mark.parametrize(("order", "cutoff"), [(2, 20.0), (5, 120.0)])
def test_lowpass_equals_sosfilt(order, cutoff):
    rng = np.random.default_rng(order)
    record = random_record(rng, 3, 500)
    lp = LowPassFilter(LowPassSpec(order=order, cutoff_hz=cutoff))
    lp.reset(3, DT)
    out = lp.run(record).rate
    sos = signal.butter(order, cutoff, fs=1.0 / DT, output="sos")
    expected = signal.sosfilt(sos, record.gyro[..., [2, 1]], axis=1)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_lowpass_first_sample_start_equals_sosfilt_steady_state():
    rng = np.random.default_rng(4)
    record = random_record(rng, 2, 300)
    lp = LowPassFilter(LowPassSpec(initial_state="first_sample"))
    lp.reset(2, DT)
    out = lp.run(record).rate
    sos = signal.butter(2, 20.0, fs=1.0 / DT, output="sos")
    x = record.gyro[..., [2, 1]]
    # zi: (sections, B, delay, axis), the time axis of x replaced by the two delays
    zi = signal.sosfilt_zi(sos)[:, None, :, None] * x[None, :, 0, None, :]
    expected, _ = signal.sosfilt(sos, x, axis=1, zi=zi)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_lowpass_cutoff_above_nyquist_is_refused():
    with pytest.raises(SpecError, match="Nyquist"):
        LowPassFilter(LowPassSpec(cutoff_hz=600.0)).reset(1, DT)


# --- forward linear prediction -----------------------------------------------------------


def ar2_record(rng, ticks: int, scale: float) -> tuple[Measurement, tuple[float, float]]:
    """y_k = 1.2·y_{k−1} − 0.5·y_{k−2} + e_k on both axes of two gimbals."""
    coefficients = (1.2, -0.5)
    e = scale * rng.standard_normal((2, ticks, 2))
    y = signal.lfilter([1.0], [1.0, -coefficients[0], -coefficients[1]], e, axis=1)
    return from_rates(y), coefficients


@pytest.mark.parametrize(
    ("variant", "step", "order"),
    [("lms", 0.002, 2), ("nlms", 0.002, 2), ("nlms", 0.01, 4)],
)
def test_predictor_converges_to_ar2_coefficients(variant, step, order):
    rng = np.random.default_rng(11)
    record, (a1, a2) = ar2_record(rng, 60000, scale=1.0)
    # ε near the tap power: without it NLMS weighs the rare samples with ‖u‖² ≈ 0 by
    # 1/‖u‖², whose mean diverges for K = 2, and the weights scatter (the mean update is
    # still zero at the true coefficients, whatever ε)
    spec = ForwardLinearPredictorSpec(
        order=order,
        step_size=step,
        variant=variant,
        regularization=1.0,
        input_bound=20.0,
        initial_weights="zero",
    )
    flp = ForwardLinearPredictor(spec)
    flp.reset(2, DT)
    history = []
    for k in range(record.time.shape[1]):
        flp.step(measurement_at(record, k))
        if k >= 40000 and k % 100 == 0:
            history.append(flp.weights)
    mean_weights = np.mean(history, axis=0)  # (B, 2, K), averaged over the late iterations
    # 0.04: the largest deviation over seeds 0-3 was 0.028 (NLMS, K = 4)
    expected = np.zeros(order)
    expected[:2] = (a1, a2)
    np.testing.assert_allclose(
        mean_weights, np.broadcast_to(expected, mean_weights.shape), atol=0.04
    )


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"step_size": 2.0}, "stability limit"),
        ({"step_size": 0.0}, "step_size"),
        ({"variant": "lms", "step_size": 0.01, "order": 32}, "outside the allowed range"),
        ({"order": 0}, "order"),
        ({"variant": "rls"}, "variant"),
    ],
)
def test_predictor_bad_spec_is_refused(changes, message):
    with pytest.raises(SpecError, match=message):
        ForwardLinearPredictorSpec(**changes)


def test_lms_sample_beyond_input_bound_is_rejected():
    spec = ForwardLinearPredictorSpec(variant="lms", order=2, step_size=1e-3, input_bound=1.0)
    flp = ForwardLinearPredictor(spec)
    flp.reset(1, DT)
    rates = np.full((1, 3, 2), 0.5)
    rates[0, 2, 1] = 2.0
    est = flp.run(from_rates(rates))
    assert est.rejected[0].tolist() == [False, False, True]


# --- complementary and pass-through ------------------------------------------------------


def test_complementary_angle_equals_lfilter():
    rng = np.random.default_rng(8)
    record = random_record(rng, 2, 400)
    spec = ComplementarySpec(angle_crossover_hz=2.0)
    filt = ComplementaryFilter(spec)
    filt.reset(2, DT)
    angle = filt.run(record).angle[..., 1]
    tau = 1.0 / (2 * math.pi * 2.0)
    a = tau / (tau + DT)
    pairs = record.accel_pairs[:, :, 1]
    theta_acc = np.arcsin(-(pairs[..., 0] + pairs[..., 1]) / (2 * STANDARD_GRAVITY))
    drive = a * DT * record.gyro[..., 1] + (1 - a) * theta_acc
    # θ̂_0 = θ_acc,0, then θ̂_k = a·θ̂_{k−1} + drive_k
    rest, _ = signal.lfilter([1.0], [1.0, -a], drive[:, 1:], axis=1, zi=a * theta_acc[:, :1])
    np.testing.assert_allclose(angle[:, 0], theta_acc[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(angle[:, 1:], rest, rtol=0, atol=1e-12)
    assert np.all(np.isnan(filt.run(record).angle[..., 0]))


def test_complementary_steady_angle_error_is_drift_times_tau():
    theta, drift, hz = 0.2, 0.01, 1.0
    ticks = 20000
    rates = np.full((1, ticks, 2), drift)
    pairs = np.full((1, ticks, 2, 2), -STANDARD_GRAVITY * math.sin(theta))
    filt = ComplementaryFilter(ComplementarySpec(angle_crossover_hz=hz))
    filt.reset(1, DT)
    angle = filt.run(from_rates(rates, pairs)).angle[0, -1, 1]
    assert angle - theta == pytest.approx(drift / (2 * math.pi * hz), rel=1e-6)


def test_passthrough_gives_axis_rates_and_holds_on_nan():
    rng = np.random.default_rng(2)
    record = random_record(rng, 2, 5)
    record.gyro[1, 3, 2] = np.nan
    filt = PassThrough()
    filt.reset(2, DT)
    est = filt.run(record)
    np.testing.assert_array_equal(est.rate[0], record.gyro[0][:, [2, 1]])
    assert est.rejected[1].tolist() == [False, False, False, True, False]
    np.testing.assert_array_equal(est.rate[1, 3], record.gyro[1, 2][[2, 1]])
    assert est.angle is None and est.gyro_drift is None


# --- every filter: batch, partial reset, step/run -----------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_batch_equals_single_runs(name):
    """B = 256 with partial resets and a NaN equals 256 runs of B = 1 fed the same
    (the published check, :func:`gimbal_sim.testing.check_filter`)."""
    batch, ticks = 256, 40 if name != "kalman" else 300
    if name == "filterpy":
        batch = 16  # one filterpy object per element: slow, and the same code path
    rng = np.random.default_rng(99)
    record = random_record(rng, batch, ticks)
    record.gyro[5, 10, 1] = np.nan
    resets = {15: np.array([3, batch - 1]), 25: np.array([0])}
    together = check_filter(lambda: build(name), record=record, resets=resets, dt=DT)
    assert together.rejected[5, 10] and together.rejected.sum() == 1
    if name == "kalman":  # both the scheduled and the frozen gain were used
        filt = build(name)
        filt.reset(batch, DT)
        for k in range(ticks):
            if k in resets:
                filt.reset(batch, DT, indices=resets[k])
            filt.step(measurement_at(record, k))
        assert 25 < filt.schedule.frozen_age <= filt.ages.min()


@pytest.mark.parametrize("name", ALL)
def test_run_equals_steps(name):
    rng = np.random.default_rng(5)
    record = random_record(rng, 3, 60)
    a, b = build(name), build(name)
    a.reset(3, DT)
    b.reset(3, DT)
    ran = a.run(record)
    stepped = stack_estimates([b.step(measurement_at(record, k)) for k in range(60)])
    for field in (
        "rate",
        "angle",
        "gyro_drift",
        "angular_acceleration",
        "accel_drift",
        "rejected",
    ):
        x, y = getattr(ran, field), getattr(stepped, field)
        assert (x is None and y is None) or np.array_equal(x, y, equal_nan=True)


@pytest.mark.parametrize("name", ALL)
def test_step_before_reset_and_partial_reset_checks(name):
    filt = build(name)
    one = measurement_at(random_record(np.random.default_rng(0), 1, 1), 0)
    with pytest.raises(SpecError, match="before reset"):
        filt.step(one)
    with pytest.raises(SpecError, match="before any full reset"):
        filt.reset(1, DT, indices=np.array([0]))
    filt.reset(2, DT)
    with pytest.raises(SpecError, match="partial reset keeps"):
        filt.reset(2, 2 * DT, indices=np.array([0]))
    with pytest.raises(SpecError, match="outside the batch"):
        filt.reset(2, DT, indices=np.array([2]))


# --- factory ------------------------------------------------------------------------------


def test_make_filter_by_name_and_from_toml():
    assert isinstance(make_filter("lowpass"), LowPassFilter)
    table = tomllib.loads('[filter]\ntype = "flp"\norder = 8\nstep_size = 0.05\n')["filter"]
    flp = make_filter(table)
    assert isinstance(flp, ForwardLinearPredictor) and flp.spec.order == 8
    spec = filter_spec({"type": "kalman", "elevation_measurements": ["rate", "angle"]})
    assert spec.elevation_measurements == ("angle", "rate")


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("kalmann", "allowed: 'passthrough', 'lowpass', 'flp', 'kalman', 'complementary'"),
        ({"order": 2}, "needs a 'type' key"),
        ({"type": "lowpass", "cutof_hz": 20}, "unknown key"),
        ({"type": "lowpass", "order": 2.5}, "order"),
    ],
)
def test_bad_filter_spec_is_refused(value, message):
    with pytest.raises(SpecError, match=message):
        make_filter(value)
