"""The information-fusion Kalman filter against filterpy, the rank conditions, the paper's
simulation, the noise derivation against generated sensor noise, and long-run covariance."""

from __future__ import annotations

import math
from types import SimpleNamespace

import allantools
import numpy as np
import pytest
import scipy.linalg
from filterpy.kalman import KalmanFilter

from gimbal_sim.filters import (
    SHARED_SCHEDULES,
    FilterPyAdapter,
    ForwardLinearPredictor,
    FusionKalmanFilter,
    FusionKalmanSpec,
    NonFiniteMeasurementError,
    ScheduleCache,
    fusion_model,
    riccati_step,
)
from gimbal_sim.signals import (
    STANDARD_GRAVITY,
    Estimate,
    Measurement,
    SensorGeometry,
    pair_angle_and_acceleration,
)
from gimbal_sim.validation import SpecError

DEG = math.pi / 180.0
FS = 1000.0
DT = 1.0 / FS
D = 0.05
GEOMETRY = SensorGeometry(np.array([D, D]))
MEMBER_STD = math.sqrt(
    5.0 * DEG**2 * 2.0 * D**2
)  # per accelerometer, so that var α_acc = 5 (°/s²)²

# Explicit noise (the paper's simulation levels) with drift noise large enough that the gain
# freezes within ~2·10⁴ ticks, so that tests reach the frozen regime quickly.
FAST = dict(
    gyro_noise=1.0 * DEG,
    acceleration_noise=math.sqrt(5.0) * DEG,
    angle_noise=MEMBER_STD / (math.sqrt(2.0) * STANDARD_GRAVITY),
    gyro_drift_noise=0.03 * DEG,
    accel_drift_noise=0.3 * DEG,
    initial_gyro_drift_std=0.5 * DEG,
    initial_accel_drift_std=1.0 * DEG,
)


def paper_sensors() -> tuple[SimpleNamespace, SimpleNamespace]:
    """Stand-ins for GyroSpec/AccelerometerSpec with the paper's simulation white noise.

    White noise as in the paper (gyro variance 1 (°/s)² and α_acc variance 5 (°/s²)² at
    1 kHz); drift terms of a typical MEMS part (the paper's are lost): gyro bias instability
    10 °/h, accelerometer 50 µg; the constant biases give the filter's prior drift spread.
    """
    gyro = SimpleNamespace(
        quantization=0.0,
        angle_random_walk=1.0 * DEG / math.sqrt(FS),
        bias_instability=10.0 * DEG / 3600.0,
        rate_random_walk=0.0,
        rate_ramp=0.0,
        bias=0.5 * DEG,
        output_rate=FS,
    )
    accel = SimpleNamespace(
        quantization=0.0,
        velocity_random_walk=MEMBER_STD / math.sqrt(FS),
        bias_instability=50e-6 * STANDARD_GRAVITY,
        acceleration_random_walk=0.0,
        bias=D * 1.0 * DEG,
    )
    return gyro, accel


def record_of(rate: np.ndarray, angle: np.ndarray, alpha: np.ndarray, rng) -> Measurement:
    """Measurements (B=1) of a motion about both axes with the paper's noise and drifts.

    gyro = rate + 0.5 °/s + N(0, (1 °/s)²) on IMU z and y; each pair member reads
    −g·sin θ (elevation only) ± d·(α + 1 °/s²) + N(0, σ_a²), σ_a set so that
    α_acc = (a₊ − a₋)/(2d) has noise variance 5 (°/s²)².
    """
    n = rate.size
    gyro = np.zeros((1, n, 3))
    gyro[0, :, 1:] = (rate + 0.5 * DEG)[:, None] + DEG * rng.standard_normal((n, 2))
    pairs = np.zeros((1, n, 2, 2))
    offset = (alpha + 1.0 * DEG) * D
    for axis in (0, 1):
        common = -STANDARD_GRAVITY * np.sin(angle) if axis == 1 else 0.0
        pairs[0, :, axis, 0] = common + offset
        pairs[0, :, axis, 1] = common - offset
    pairs += MEMBER_STD * rng.standard_normal(pairs.shape)
    return Measurement(
        time=(np.arange(n) * DT)[None], gyro=gyro, accel_pairs=pairs, encoder=np.zeros((1, n, 2))
    )


def sine_record(ticks: int, rng, amplitude=2.0 * DEG, hz=1.0) -> Measurement:
    w = 2.0 * math.pi * hz
    t = np.arange(ticks) * DT
    rate = amplitude * np.sin(w * t)
    return record_of(
        rate, amplitude / w * (1.0 - np.cos(w * t)), amplitude * w * np.cos(w * t), rng
    )


def measurement_rows(model, measurement: Measurement) -> np.ndarray:
    """z (B, m) in the order of model.measurements, assembled here from the signal definitions."""
    angle, alpha = pair_angle_and_acceleration(measurement.accel_pairs, GEOMETRY)
    source = {"angle": angle, "angular_acceleration": alpha}
    columns = []
    for axis, name in model.measurements:
        if name == "rate":
            columns.append(measurement.gyro[:, (2, 1)[axis]])  # azimuth: IMU z, elevation: IMU y
        else:
            columns.append(source[name][:, axis])
    return np.stack(columns, axis=1)


def filterpy_twin(model) -> KalmanFilter:
    kf = KalmanFilter(dim_x=model.A.shape[0], dim_z=model.C.shape[0])
    kf.F, kf.H, kf.Q, kf.R = model.A, model.C, model.Q, model.R
    kf.x, kf.P = model.x0[:, None].copy(), model.P0.copy()
    return kf


def tick(record: Measurement, k: int) -> Measurement:
    return Measurement(
        time=record.time[:, k],
        gyro=record.gyro[:, k],
        accel_pairs=record.accel_pairs[:, k],
        encoder=record.encoder[:, k],
    )


@pytest.mark.parametrize(
    ("tolerance", "ticks", "state_tol"),
    [(1e-12, 24000, 1e-9), (1e-6, 3000, None)],
    ids=["tight: states to 1e-9 past the freeze", "coarse: gain bound only"],
)
def test_matches_filterpy_kalman_filter(tolerance, ticks, state_tol):
    rng = np.random.default_rng(1)
    filt = FusionKalmanFilter(FusionKalmanSpec(**FAST, gain_tolerance=tolerance))
    filt.reset(1, DT)
    model, schedule = filt.model, filt.schedule
    kf = filterpy_twin(model)
    record = sine_record(ticks, rng)
    bound = tolerance * np.abs(schedule.steady_gain).max()
    worst_state = worst_gain = 0.0
    for k in range(ticks):
        m = tick(record, k)
        schedule.ensure(k)
        used = (schedule.gain(k), schedule.gains(np.array([k, k]))[1])  # one, batch
        filt.step(m)
        kf.predict()
        kf.update(measurement_rows(model, m)[0])
        worst_gain = max(worst_gain, *(np.abs(u - kf.K).max() for u in used))
        worst_state = max(worst_state, np.abs(filt.state[0] - kf.x[:, 0]).max())
    assert schedule.knots < ticks  # the table is compressed, not one gain per age
    assert worst_gain <= bound
    if state_tol is not None:
        assert schedule.frozen_age is not None and schedule.frozen_age < ticks - 1000
        assert worst_state <= state_tol


def test_schedules_are_shared_through_an_explicit_cache():
    spec = FusionKalmanSpec(**FAST)
    own = ScheduleCache(size=1)
    shared, also_shared, apart = (
        FusionKalmanFilter(spec),
        FusionKalmanFilter(spec),
        FusionKalmanFilter(spec, schedules=own),
    )
    for f in (shared, also_shared, apart):
        f.reset(1, DT)
    assert shared.schedules is SHARED_SCHEDULES and shared.schedule is also_shared.schedule
    assert apart.schedule is not shared.schedule
    np.testing.assert_array_equal(apart.schedule.gain(0), shared.schedule.gain(0))
    assert own.get(apart.model, spec.gain_tolerance) is apart.schedule
    FusionKalmanFilter(FusionKalmanSpec(**dict(FAST, gyro_noise=2 * DEG)), schedules=own).reset(
        1, DT
    )
    assert own.get(apart.model, spec.gain_tolerance) is not apart.schedule  # size 1: evicted
    with pytest.raises(SpecError, match="size = 0"):
        ScheduleCache(size=0)


def test_elevation_model_is_controllable_and_observable():
    model = fusion_model(FusionKalmanSpec(**FAST), DT, GEOMETRY)
    el = [i for i, (axis, _) in enumerate(model.states) if axis == 1]
    rows = [i for i, (axis, _) in enumerate(model.measurements) if axis == 1]
    a, c = model.A[np.ix_(el, el)], model.C[np.ix_(rows, el)]
    d = model.D[el][:, np.abs(model.D[el]).sum(axis=0) > 0]
    n = len(el)
    assert n == 5 and len(rows) == 3
    obs = np.vstack([c @ np.linalg.matrix_power(a, k) for k in range(n)])
    ctrl = np.hstack([np.linalg.matrix_power(a, k) @ d for k in range(n)])
    assert np.linalg.matrix_rank(obs) == n
    assert np.linalg.matrix_rank(ctrl) == n


def test_azimuth_gyro_drift_without_angle_is_refused():
    spec = dict(FAST, azimuth_states=("rate", "gyro_drift", "angular_acceleration", "accel_drift"))
    with pytest.raises(SpecError, match=r"gyro_drift.*cannot be estimated") as err:
        fusion_model(FusionKalmanSpec(**spec), DT, GEOMETRY)
    assert "rate" in str(err.value) and "allow_unobservable" in str(err.value)
    model = fusion_model(FusionKalmanSpec(**spec, allow_unobservable=True), DT, GEOMETRY)
    az = [i for i, (axis, _) in enumerate(model.states) if axis == 0]
    rows = [i for i, (axis, _) in enumerate(model.measurements) if axis == 0]
    a, c = model.A[np.ix_(az, az)], model.C[np.ix_(rows, az)]
    obs = np.vstack([c @ np.linalg.matrix_power(a, k) for k in range(len(az))])
    assert np.linalg.matrix_rank(obs) == len(az) - 1  # rate and drift seen only as their sum


def test_drift_without_process_noise_is_refused():
    spec = FusionKalmanSpec(**dict(FAST, gyro_drift_noise=0.0))
    with pytest.raises(
        SpecError, match=r"elevation: the state\(s\) gyro_drift receive no process"
    ):
        fusion_model(spec, DT, GEOMETRY)


def test_paper_static_simulation():
    """Zero rate, 60 s at 1 kHz: Kalman below FLP below raw; the drifts found (paper §3.3)."""
    rng = np.random.default_rng(2019)
    n = int(60 * FS)
    zero = np.zeros(n)
    record = record_of(zero, zero, zero, rng)
    gyro, accel = paper_sensors()
    kalman = FusionKalmanFilter(gyro=gyro, accelerometer=accel)
    kalman.reset(1, DT)
    est = kalman.run(record)
    flp = ForwardLinearPredictor()
    flp.reset(1, DT)
    predicted = flp.run(record).rate
    late = slice(n // 2, None)  # after convergence
    raw = np.var(record.gyro[0, late][:, [2, 1]], axis=0) / DEG**2
    var_kalman = np.var(est.rate[0, late], axis=0) / DEG**2
    var_flp = np.var(predicted[0, late], axis=0) / DEG**2
    drift = est.gyro_drift[0, late, 1] / DEG
    accel_drift = est.accel_drift[0, late].mean(axis=0) / DEG
    print(
        f"\npaper static (°/s)², az/el: raw {raw}, Kalman {var_kalman} (paper 0.0056), "
        f"FLP {var_flp} (paper 0.0119); gyro drift {drift.min():.4f}…{drift.max():.4f} °/s; "
        f"accel drift mean {accel_drift} °/s²"
    )
    assert np.all(var_kalman < var_flp) and np.all(var_flp < raw)
    assert np.all(np.abs(drift - 0.5) < 0.02)
    assert np.all(np.isnan(est.gyro_drift[0, :, 0]))  # azimuth: not estimable, absent
    assert np.all(np.abs(accel_drift - 1.0) < 0.1)


def test_measurement_noise_matches_generated_sensor_noise():
    """σ_g², σ_α², σ_θ² against samples generated as the design notes prescribe."""
    rng = np.random.default_rng(7)
    n = 400_000
    arw, quant = 0.3 * DEG / math.sqrt(FS), 2e-5  # rad/√s, rad
    vrw, vquant = 1e-3, 2e-6  # m/s/√s, m/s
    gyro = SimpleNamespace(
        quantization=quant,
        angle_random_walk=arw,
        bias_instability=1e-5,
        rate_random_walk=0.0,
        bias=0.0,
        output_rate=0.0,
    )
    accel = SimpleNamespace(
        quantization=vquant,
        velocity_random_walk=vrw,
        bias_instability=1e-4,
        acceleration_random_walk=0.0,
        bias=0.0,
    )
    noise = fusion_model(FusionKalmanSpec(), DT, GEOMETRY, gyro, accel).noise

    def white_plus_quantization(n_density, q, shape):
        # white rate noise of std N/√T, plus white angle noise of std Q differenced over T
        angle = q * rng.standard_normal((shape[0] + 1, *shape[1:]))
        return n_density * math.sqrt(FS) * rng.standard_normal(shape) + np.diff(angle, axis=0) / DT

    rate = white_plus_quantization(arw, quant, (n,))
    assert np.var(rate) == pytest.approx(noise.gyro[1] ** 2, rel=0.02)
    members = white_plus_quantization(vrw, vquant, (n, 2, 2))
    angle, alpha = pair_angle_and_acceleration(members, GEOMETRY)
    assert np.var(alpha[:, 1]) == pytest.approx(noise.angular_acceleration[1] ** 2, rel=0.02)
    assert np.var(angle[:, 1]) == pytest.approx(noise.angle[1] ** 2, rel=0.02)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_drift_random_walk_matches_bias_instability_floor(seed):
    """The random walk standing in for bias instability B has Allan deviation 0.664·B at τ_B."""
    b, tau = 10.0 * DEG / 3600.0, 100.0
    gyro = SimpleNamespace(
        quantization=0.0,
        angle_random_walk=1e-4,
        bias_instability=b,
        rate_random_walk=0.0,
        bias=0.0,
        output_rate=0.0,
    )
    accel = SimpleNamespace(
        quantization=0.0,
        velocity_random_walk=1e-3,
        bias_instability=1e-4,
        acceleration_random_walk=0.0,
        bias=0.0,
    )
    spec = FusionKalmanSpec(bias_correlation_time=tau)
    walk_density = fusion_model(spec, DT, GEOMETRY, gyro, accel).noise.gyro_drift[1]
    rate = 1.0  # Hz: the walk sampled once a second for 3·10⁴ s
    steps = (
        walk_density * math.sqrt(1.0 / rate) * np.random.default_rng(seed).standard_normal(30000)
    )
    adev = allantools.oadev(np.cumsum(steps), rate=rate, data_type="freq", taus=[tau])[1]
    assert adev[0] == pytest.approx(math.sqrt(2.0 * math.log(2.0) / math.pi) * b, rel=0.1)


def test_covariance_stays_symmetric_psd_for_1e7_steps():
    """The Joseph recursion reaches an exact fixed point (or cycle) of floating point; the
    iterate at step 10⁷ is then known exactly without running all 10⁷ steps."""
    model = fusion_model(FusionKalmanSpec(**FAST), DT, GEOMETRY)
    p = model.P0.copy()
    seen: dict[bytes, int] = {}
    history: list[np.ndarray] = []
    for k in range(1, 200_001):
        _, p = riccati_step(model.A, model.C, model.Q, model.R, p)
        key = p.tobytes()
        if key in seen:
            start = seen[key]
            period = k - start
            break
        if k > 5000:
            seen[key] = k
            history.append(p)
    else:
        pytest.fail("no exact fixed point or cycle within 2·10⁵ steps")
    at_1e7 = history[start - 5001 + (10**7 - start) % period]
    assert np.array_equal(at_1e7, at_1e7.T)
    eig = np.linalg.eigvalsh(at_1e7)
    assert eig.min() >= -1e-15 * eig.max()
    # the fixed point is the posterior of the steady-state (DARE) solution
    prior = scipy.linalg.solve_discrete_are(model.A.T, model.C.T, model.Q, model.R)
    s = model.C @ prior @ model.C.T + model.R
    post = prior - prior @ model.C.T @ np.linalg.solve(s, model.C @ prior)
    assert np.allclose(at_1e7, post, rtol=1e-6, atol=1e-9 * np.abs(post).max())


def test_nonfinite_measurement_is_skipped_and_flagged():
    rng = np.random.default_rng(3)
    spec = FusionKalmanSpec(**FAST)
    filt, twin = FusionKalmanFilter(spec), FusionKalmanFilter(spec)
    for f in (filt, twin):
        f.reset(3, DT)
    for _ in range(50):
        m = Measurement(
            time=np.zeros(3),
            gyro=0.01 * rng.standard_normal((3, 3)),
            accel_pairs=0.05 * rng.standard_normal((3, 2, 2)),
            encoder=np.zeros((3, 2)),
        )
        filt.step(m)
        twin.step(m)
    before = filt.state
    bad_gyro = m.gyro.copy()
    bad_gyro[1, 1] = np.nan
    bad = Measurement(time=m.time, gyro=bad_gyro, accel_pairs=m.accel_pairs, encoder=m.encoder)
    est = filt.step(bad)
    twin.step(m)
    assert est.rejected.tolist() == [False, True, False]
    assert np.all(np.isfinite(est.rate))
    np.testing.assert_allclose(filt.state[1], before[1] @ filt.model.A.T, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(filt.state[[0, 2]], twin.state[[0, 2]])
    strict = FusionKalmanFilter(FusionKalmanSpec(**FAST, on_nonfinite="raise"))
    strict.reset(3, DT)
    with pytest.raises(NonFiniteMeasurementError, match=r"element\(s\) \[1\]"):
        strict.step(bad)
    assert np.array_equal(strict.state, np.zeros_like(strict.state))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"gyro_noise": -1.0}, "gyro_noise"),
        ({"acceleration_noise": [1.0, 0.0]}, "acceleration_noise"),
        ({"gain_tolerance": 0.5}, "gain_tolerance"),
        ({"azimuth_measurements": ["angle", "rate"]}, "gravity gives no angle"),
        ({"elevation_states": ["rate", "speed"]}, "elevation_states"),
        ({"on_nonfinite": "ignore"}, "on_nonfinite"),
    ],
)
def test_bad_spec_is_refused(changes, message):
    with pytest.raises(SpecError, match=message):
        FusionKalmanSpec(**dict(FAST, **changes))


def test_sensor_without_white_noise_is_refused_at_reset():
    gyro, accel = paper_sensors()
    gyro.angle_random_walk = 0.0
    filt = FusionKalmanFilter(gyro=gyro, accelerometer=accel)
    with pytest.raises(SpecError, match=r"'rate' measurement is 0\.0; R must be positive"):
        filt.reset(1, DT)


def test_missing_sensor_spec_is_refused_at_construction():
    with pytest.raises(SpecError, match="gyro_noise is not given"):
        FusionKalmanFilter(FusionKalmanSpec())


def test_wrong_measurement_shape_is_refused():
    filt = FusionKalmanFilter(FusionKalmanSpec(**FAST))
    filt.reset(2, DT)
    m = Measurement(
        time=np.zeros(2), gyro=np.zeros((3, 3)), accel_pairs=np.zeros((2, 2, 2)), encoder=None
    )
    with pytest.raises(SpecError, match="shape"):
        filt.step(m)


def test_filterpy_adapter_default_matches_fusion_filter():
    rng = np.random.default_rng(5)
    spec = FusionKalmanSpec(**FAST)
    record = sine_record(400, rng)
    fusion, adapter = FusionKalmanFilter(spec), FilterPyAdapter(spec=spec)
    for f in (fusion, adapter):
        f.reset(1, DT)
    a, b = fusion.run(record), adapter.run(record)
    for name in ("rate", "angle", "gyro_drift", "angular_acceleration", "accel_drift"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-9)


def test_filterpy_adapter_with_own_factory_and_mappings():
    """A user's 2-state filterpy design behind the protocol equals driving it by hand."""

    def factory(dt, geometry):
        kf = KalmanFilter(dim_x=2, dim_z=2)
        kf.F, kf.H = np.eye(2), np.eye(2)
        kf.Q, kf.R, kf.P = 1e-6 * np.eye(2), 1e-4 * np.eye(2), np.eye(2)
        return kf

    adapter = FilterPyAdapter(
        factory,
        to_measurement=lambda m: m.axis_rates(),
        to_estimate=lambda x: Estimate(rate=x),
    )
    adapter.reset(2, DT)
    rng = np.random.default_rng(6)
    rates = 0.01 + 0.01 * rng.standard_normal((2, 30, 2))
    rates[1, 12, 0] = np.inf
    gyro = np.zeros((2, 30, 3))
    gyro[..., 2], gyro[..., 1] = rates[..., 0], rates[..., 1]
    record = Measurement(
        time=np.zeros((2, 30)),
        gyro=gyro,
        accel_pairs=np.zeros((2, 30, 2, 2)),
        encoder=np.zeros((2, 30, 2)),
    )
    est = adapter.run(record)
    assert est.rejected.sum() == 1 and est.rejected[1, 12]
    for b in range(2):
        kf = factory(DT, GEOMETRY)
        for k in range(30):
            kf.predict()
            kf.update(None if (b, k) == (1, 12) else rates[b, k])
            np.testing.assert_array_equal(est.rate[b, k], kf.x[:, 0])
