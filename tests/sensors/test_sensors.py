"""Sensor models: textbook Allan slopes, deterministic error terms, presets, the sensor suite."""

from __future__ import annotations

import dataclasses
import math

import allantools
import numpy as np
import pytest
from scipy.signal import butter, lfilter, lfilter_zi

from gimbal_sim.allan import allan_deviation, analyse
from gimbal_sim.kernels import HAND_OVER, OK
from gimbal_sim.sensors import (
    AccelerometerModel,
    AccelerometerSpec,
    GyroModel,
    GyroSpec,
    SensorSuite,
    SensorSuiteSpec,
    available_presets,
    load_preset,
    simulate_static,
    spec_from_datasheet,
)
from gimbal_sim.sensors.kernels import filter_sample
from gimbal_sim.sensors.noise import (
    BLOCK,
    FLICKER_FLOOR,
    FlickerNoise,
    GaussMarkov,
    RandomWalk,
    Sinusoid,
    WhiteNoise,
    flicker_components,
    gauss_markov_avar,
    row_generators,
)
from gimbal_sim.sensors.stream import NoiseStream
from gimbal_sim.sensors.suite import suite_row
from gimbal_sim.signals import (
    Measurement,
    PlantTruth,
    SensorGeometry,
    pair_angle_and_acceleration,
)
from gimbal_sim.validation import SpecError

DEG = math.pi / 180
G = 9.80665


def loglog_slope(taus, adev, low, high):
    use = (taus >= low) & (taus <= high)
    return np.polyfit(np.log(taus[use]), np.log(adev[use]), 1)[0]


def make_truth(batch: int, rng: np.random.Generator, t: float = 0.0) -> PlantTruth:
    """Random values of the right shape for every truth field (time = t)."""
    shapes = {"accel_specific_force": (2, 2, 3), "payload_quat": (4,), "payload_rotation": (3, 3)}
    shapes |= dict.fromkeys(
        ("joint_angle", "joint_rate", "joint_acceleration", "los_angles", "motor_torque"), (2,)
    )
    shapes |= dict.fromkeys(("carrier_position", "carrier_velocity", "carrier_acceleration"), (6,))
    values = {
        f.name: rng.standard_normal((batch, *shapes.get(f.name, (3,))))
        for f in dataclasses.fields(PlantTruth)
    }
    values["time"] = np.full(batch, t)
    return PlantTruth(**values)


# ---------------------------------------------------------------- each generator alone


def test_white_rate_noise_has_slope_minus_half_and_level_n():
    n_coef = 2e-3
    y = simulate_static(
        GyroSpec(angle_random_walk=n_coef), 100.0, 1000.0, np.random.default_rng(0)
    )[:, 0]
    taus, adev = allan_deviation(y, 100.0)
    assert loglog_slope(taus, adev, 0.01, 10) == pytest.approx(-0.5, abs=0.02)
    np.testing.assert_allclose(adev[taus <= 10] * np.sqrt(taus[taus <= 10]), n_coef, rtol=0.05)


def test_gauss_markov_avar_formula_matches_allantools_on_a_simulated_ar1():
    fs, tc = 10.0, 3.0
    phi = math.exp(-1 / (tc * fs))
    rng = np.random.default_rng(2)
    w = rng.standard_normal(400_000) * math.sqrt(1 - phi**2)
    x = lfilter([1.0], [1.0, -phi], w, zi=[phi * rng.standard_normal()])[0]
    taus, adev, _, _ = allantools.oadev(x, rate=fs, data_type="freq", taus="octave")
    use = taus <= 200
    np.testing.assert_allclose(adev[use] ** 2, gauss_markov_avar(taus[use], tc, fs), rtol=0.1)


def test_flicker_design_is_flat_over_its_band():
    times, weights = flicker_components(0.5, 2000.0, 100.0)
    grid = np.geomspace(0.5, 2000.0, 300)
    total = sum(w * gauss_markov_avar(grid, t, 100.0) for t, w in zip(times, weights, strict=True))
    np.testing.assert_allclose(total, FLICKER_FLOOR, rtol=0.01)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_flicker_noise_has_a_flat_floor_of_0664_b(seed):
    b = 1e-4
    spec = GyroSpec(bias_instability=b, bias_instability_band=(1.0, 1000.0))
    y = simulate_static(spec, 10.0, 20_000.0, np.random.default_rng(seed))[:, 0]
    taus, adev = allan_deviation(y, 10.0)
    band = (taus >= 2) & (taus <= 200)
    assert abs(loglog_slope(taus, adev, 2, 200)) < 0.06
    np.testing.assert_allclose(adev[band] / (math.sqrt(FLICKER_FLOOR) * b), 1.0, atol=0.1)
    assert np.mean(adev[band]) / (0.664 * b) == pytest.approx(1.0, abs=0.05)


def test_rate_random_walk_has_slope_plus_half():
    k = 1e-5
    y = simulate_static(GyroSpec(rate_random_walk=k), 10.0, 20_000.0, np.random.default_rng(4))[
        :, 1
    ]
    taus, adev = allan_deviation(y, 10.0)
    assert loglog_slope(taus, adev, 1, 1000) == pytest.approx(0.5, abs=0.08)
    use = (taus >= 1) & (taus <= 300)
    np.testing.assert_allclose(adev[use] / (k * np.sqrt(taus[use] / 3)), 1.0, atol=0.2)


def test_rate_ramp_gives_exactly_r_tau_over_root_two():
    r = 3e-6
    y = simulate_static(GyroSpec(rate_ramp=r), 10.0, 1000.0, np.random.default_rng(5))
    taus, adev = allan_deviation(y, 10.0)
    np.testing.assert_allclose(adev, np.outer(r * taus / math.sqrt(2), np.ones(3)), rtol=1e-6)
    # the ramp's sign is drawn per axis; its magnitude is R·t
    np.testing.assert_allclose(np.abs(y[-1]), r * (y.shape[0] - 1) / 10.0, rtol=1e-9)


def test_angle_quantization_has_slope_minus_one():
    q = 1e-4
    y = simulate_static(GyroSpec(quantization=q), 100.0, 500.0, np.random.default_rng(6))[:, 2]
    taus, adev = allan_deviation(y, 100.0)
    assert loglog_slope(taus, adev, 0.01, 10) == pytest.approx(-1.0, abs=0.02)
    np.testing.assert_allclose(adev[taus <= 1] * taus[taus <= 1] / math.sqrt(3), q, rtol=0.03)


def test_lsb_rounding_is_white_noise_of_variance_lsb_squared_over_12():
    lsb, fs = 1e-3, 100.0
    spec = GyroSpec(angle_random_walk=20 * lsb / math.sqrt(fs))  # 20 LSB per sample
    plain = simulate_static(spec, fs, 2000.0, np.random.default_rng(7))
    rounded = simulate_static(
        dataclasses.replace(spec, lsb=lsb), fs, 2000.0, np.random.default_rng(7)
    )
    error = (rounded - plain).ravel()
    assert np.all(np.abs(error) <= lsb / 2 + 1e-15)
    assert np.var(error) == pytest.approx(lsb**2 / 12, rel=0.02)
    taus, adev = allan_deviation(rounded - plain, fs)
    assert loglog_slope(taus, adev[:, 0], 0.01, 10) == pytest.approx(-0.5, abs=0.03)


# ---------------------------------------------------------------- determinism and batching


def full_spec(**changes) -> GyroSpec:
    base = GyroSpec(
        quantization=1e-5,
        angle_random_walk=1e-3,
        bias_instability=1e-4,
        bias_instability_band=(0.05, 20.0),
        rate_random_walk=1e-5,
        rate_ramp=1e-6,
        bias=(0.01, -0.02, 0.03),
        turn_on_bias=0.01,
        scale_factor_error=0.02,
        misalignment=(0.001, -0.002, 0.003),
        g_sensitivity=1e-4,
        range=10.0,
        lsb=1e-5,
        bandwidth=40.0,
        output_rate=250.0,
        delay=0.002,
    )
    return dataclasses.replace(base, **changes)


def test_same_seed_same_samples_different_seed_different():
    spec = full_spec()
    a = simulate_static(spec, 1000.0, 30.0, np.random.default_rng(11))
    b = simulate_static(spec, 1000.0, 30.0, np.random.default_rng(11))
    c = simulate_static(spec, 1000.0, 30.0, np.random.default_rng(12))
    np.testing.assert_array_equal(a, b)
    assert np.mean(a == c) < 0.01


def test_tick_by_tick_equals_one_block():
    spec = full_spec()
    rng = np.random.default_rng(0)
    rate, force = rng.standard_normal((2, 3, 2500, 3))
    ticked = GyroModel(spec)
    ticked.reset(3, 1000.0, np.random.default_rng(1))
    steps = np.stack([ticked.step(rate[:, i], force[:, i]) for i in range(2500)], axis=1)
    block = GyroModel(spec)
    block.reset(3, 1000.0, np.random.default_rng(1))
    np.testing.assert_array_equal(steps, block.run(rate, force))


@pytest.mark.parametrize(
    "order, cutoff, fs", [(1, 5.0, 1000.0), (2, 188.0, 1000.0), (4, 23.7, 100.0)]
)
def test_one_sample_filter_equals_scipy_lfilter_to_the_last_bit(order, cutoff, fs):
    """The per-tick IIR update the sensors use (``filter_sample``) gives lfilter's output
    and final state bit for bit, from lfilter's own steady-state initial condition."""
    b, a = butter(order, cutoff, fs=fs)
    x = np.random.default_rng(order).standard_normal((5, 400, 3))
    zi = lfilter_zi(b, a)[None, :, None] * x[:, :1, :]
    expected, final = lfilter(b, a, x, axis=1, zi=zi.copy())
    state = zi.copy()
    got = np.concatenate([filter_sample(b, a, x[:, k : k + 1], state) for k in range(400)], 1)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(state, final)


def test_partial_reset_keeps_the_other_rows_and_restarts_the_chosen_ones():
    spec = GyroSpec(
        angle_random_walk=1e-3,
        rate_random_walk=1e-3,
        rate_ramp=1e-2,
        bias_instability=1e-3,
        bias_instability_band=(0.1, 10.0),
        turn_on_bias=1.0,
    )
    zeros = np.zeros((4, 3))
    reference, model = GyroModel(spec), GyroModel(spec)
    reference.reset(4, 100.0, np.random.default_rng(3))
    model.reset(4, 100.0, np.random.default_rng(3))
    for _ in range(1500):
        np.testing.assert_array_equal(reference.step(zeros), model.step(zeros))
    model.reset(4, 100.0, np.random.default_rng(99), indices=np.array([1, 3]))
    before = reference.step(zeros)
    after = np.stack([model.step(zeros) for _ in range(500)], axis=1)
    expected = np.stack([before, *[reference.step(zeros) for _ in range(499)]], axis=1)
    # the others keep their state and their own noise streams
    np.testing.assert_array_equal(after[[0, 2]], expected[[0, 2]])
    # restarted: a new turn-on bias, the ramp from t = 0 and the random walk from 0
    assert np.all(model.turn_on_bias[[1, 3]] != reference.turn_on_bias[[1, 3]])
    np.testing.assert_array_equal(model.tick[[1, 3]], 500)
    drift = after[[1, 3], 0] - model.turn_on_bias[[1, 3]]
    assert np.all(np.abs(drift) < 0.2 * np.abs(before[[1, 3]] - reference.turn_on_bias[[1, 3]]))


def test_deterministic_errors_follow_the_model():
    spec = GyroSpec(
        bias=(0.1, 0.2, 0.3),
        scale_factor_error=(0.01, -0.02, 0.0),
        misalignment=(0.0, 0.0, 0.01),
        g_sensitivity=0.001,
    )
    gyro = GyroModel(spec)
    gyro.reset(1, 100.0, np.random.default_rng(0))
    out = gyro.step(np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 9.8]]))
    # a triad turned by +0.01 rad about z sees body x as (1, −0.01, 0); gains 1.01, 0.98, 1
    expected = np.array([1.01, 0.98 * -0.01, 0.0]) + np.array([0.1, 0.2, 0.3 + 0.0098])
    np.testing.assert_allclose(out[0], expected, rtol=1e-12)
    cross = np.array([[0, 0.02, 0], [0, 0, 0], [-0.01, 0, 0]])
    accel = AccelerometerModel(AccelerometerSpec(misalignment=cross.tolist()))
    accel.reset(1, 100.0, np.random.default_rng(0))
    np.testing.assert_allclose(accel.step(np.array([[1.0, 2.0, 3.0]]))[0], (1.04, 2, 2.99))


def test_saturation_and_lsb():
    gyro = GyroModel(GyroSpec(range=1.0, lsb=0.3))
    gyro.reset(1, 100.0, np.random.default_rng(0))
    out = gyro.run(np.array([[[5.0, -5.0, 0.44]]]))
    np.testing.assert_allclose(out[0, 0], (0.9, -0.9, 0.3))


def test_bandwidth_is_minus_3_db_at_its_frequency():
    fs, fc = 1000.0, 50.0
    t = np.arange(4000) / fs
    tone = np.sin(2 * np.pi * fc * t)
    gyro = GyroModel(GyroSpec(bandwidth=fc))
    gyro.reset(1, fs, np.random.default_rng(0))
    out = gyro.run(np.broadcast_to(tone[None, :, None], (1, t.size, 3)))[0, 2000:, 0]
    assert np.sqrt(2 * np.mean(out**2)) == pytest.approx(1 / math.sqrt(2), rel=1e-3)


def test_decimation_holds_samples_and_keeps_the_noise_density():
    n_coef = 1e-3
    spec = GyroSpec(angle_random_walk=n_coef, output_rate=100.0)
    gyro = GyroModel(spec)
    gyro.reset(1, 1000.0, np.random.default_rng(0))
    out = gyro.run(np.zeros((1, 100, 3)))[0]
    # an output at the last tick of every 10 (9, 19, ...), held until the next; the
    # ticks before the first hold the first tick's value
    held = out[9:99].reshape(9, 10, 3)
    assert np.all(held == held[:, :1]) and np.all(out[:9] == out[0])
    assert not np.any(out[8] == out[9])
    record = simulate_static(spec, 1000.0, 2000.0, np.random.default_rng(1))
    assert record.shape == (200_000, 3)
    taus, adev = allan_deviation(record, 100.0)
    use = taus <= 10
    np.testing.assert_allclose(adev[use] * np.sqrt(taus[use])[:, None], n_coef, rtol=0.06)


def test_delay_shifts_the_output_by_whole_ticks():
    gyro = GyroModel(GyroSpec(delay=0.003))
    gyro.reset(1, 1000.0, np.random.default_rng(0))
    step_input = np.zeros((1, 10, 3))
    step_input[0, 5:] = 1.0
    step_input[0, 0] = 0.5  # the line starts settled on the first input
    out = gyro.run(step_input)[0, :, 0]
    np.testing.assert_array_equal(out, [0.5, 0.5, 0.5, 0.5, 0, 0, 0, 0, 1, 1])


def test_turn_on_bias_is_drawn_per_reset_with_its_std():
    accel = AccelerometerModel(AccelerometerSpec(turn_on_bias=0.05))
    accel.reset(4000, 100.0, np.random.default_rng(0))
    out = accel.step(np.zeros((4000, 3)))
    assert np.std(out) == pytest.approx(0.05, rel=0.03)
    assert abs(np.mean(out)) < 0.003


# ---------------------------------------------------------------- per-gimbal streams

FS = 1000.0
RESTARTS = {777: ([1], 877), 1500: ([3], 1600)}
"""Tick → (the element restarted alone there, its seed); neither tick is on a block's edge."""
AFTER = 3000
"""Ticks compared after each restart."""


def every_process(fs: float = FS) -> list:
    return [
        WhiteNoise(1e-3),
        FlickerNoise(1e-4, (0.05, 20.0), fs),
        RandomWalk(1e-5),
        GaussMarkov((1e-3, 2e-3, 3e-3), 0.2, fs),
        Sinusoid(2e-3, 37.0, fs),
    ]


@pytest.mark.parametrize("process", every_process(), ids=lambda p: type(p).__name__)
def test_a_process_gives_the_same_bits_in_one_call_or_block_by_block(process):
    whole, split = (row_generators(np.random.default_rng(0), 3, 1)[:, 0] for _ in range(2))
    state_whole, state_split = process.start(whole, 3), process.start(split, 3)
    once = process.generate(state_whole, (3, 3 * BLOCK, 3), whole)
    blocks = [process.generate(state_split, (3, BLOCK, 3), split) for _ in range(3)]
    np.testing.assert_array_equal(once, np.concatenate(blocks, axis=1))


def test_a_stream_gives_the_same_bits_however_its_samples_are_taken():
    record = NoiseStream(every_process(), 2, 3, np.random.default_rng(0)).take(5000).copy()
    stream = NoiseStream(every_process(), 2, 3, np.random.default_rng(0))
    pieces = [stream.take(n).copy() for n in (1, 700, 1, 1400, 2000, 898)]
    np.testing.assert_array_equal(record, np.concatenate(pieces, axis=1))


def every_term_suite() -> SensorSuiteSpec:
    """A suite whose gyro and accelerometers have every error term."""
    gyro = full_spec(gauss_markov=((2e-3, 0.05), (1e-3, 2.0)), sinusoids=((3e-3, 37.0),))
    names = ({f.name for f in dataclasses.fields(cls)} for cls in (GyroSpec, AccelerometerSpec))
    shared = {name: getattr(gyro, name) for name in set.intersection(*names)}
    accelerometer = AccelerometerSpec(
        **shared | {"range": 40.0},
        velocity_random_walk=1e-3,
        acceleration_random_walk=1e-5,
        acceleration_ramp=1e-6,
    )
    return SensorSuiteSpec(
        gyro=gyro, accelerometer=accelerometer, encoder_resolution=1e-4, pair_bias=(1e-3, 2e-3)
    )


STREAM_SPECS = {
    "mpu6050-gyro": load_preset("mpu6050").gyro,
    "mpu6050-accelerometer": load_preset("mpu6050").accelerometer,
    "every-term-gyro": every_term_suite().gyro,
    "every-term-accelerometer": every_term_suite().accelerometer,
}


def model_run(spec, inputs: np.ndarray, seed: int = 0, restarts: dict | None = None):
    """Outputs (ticks, B, 3) of a model reset with ``seed``, restarted at tick t as
    ``restarts[t]`` = (indices, seed) says; ``inputs`` (k, ticks, B, 3) are the step
    arguments (the gyro's rate and specific force, the accelerometer's force)."""
    restarts = restarts or {}
    model = GyroModel(spec) if isinstance(spec, GyroSpec) else AccelerometerModel(spec)
    batch = inputs.shape[2]
    model.reset(batch, FS, np.random.default_rng(seed))
    out = np.empty(inputs.shape[1:])
    for t in range(inputs.shape[1]):
        if t in restarts:
            indices, again = restarts[t]
            model.reset(batch, FS, np.random.default_rng(again), np.array(indices))
        out[t] = model.step(*inputs[:, t])
    return out


@pytest.mark.parametrize("spec", STREAM_SPECS.values(), ids=STREAM_SPECS.keys())
def test_a_model_element_restarted_alone_is_a_batch_of_one(spec):
    arguments = 2 if isinstance(spec, GyroSpec) else 1
    inputs = np.random.default_rng(1).standard_normal((arguments, max(RESTARTS) + AFTER, 5, 3))
    out = model_run(spec, inputs, restarts=RESTARTS)
    for t, ([i], seed) in RESTARTS.items():
        window = slice(t, t + AFTER)
        alone = model_run(spec, inputs[:, window, i : i + 1], seed)
        np.testing.assert_array_equal(out[window, i], alone[:, 0], err_msg=f"element {i}")
    # the elements never restarted are those of a run without restarts
    kept = [0, 2, 4]
    np.testing.assert_array_equal(out[:, kept], model_run(spec, inputs)[:, kept])


def truth_rows(truth: PlantTruth, rows) -> PlantTruth:
    return PlantTruth(**{f.name: getattr(truth, f.name)[rows] for f in dataclasses.fields(truth)})


def suite_run(spec, truths: list, seed: int = 0, restarts: dict | None = None) -> list:
    """Measurements of a suite fed ``truths``, reset with ``seed``, restarted at tick t as
    ``restarts[t]`` = (indices, seed) says."""
    restarts = restarts or {}
    suite = SensorSuite(spec, FS)
    suite.reset(truths[0].time.size, np.random.default_rng(seed))
    out = []
    for t, truth in enumerate(truths):
        if t in restarts:
            indices, again = restarts[t]
            suite.reset(suite.batch, np.random.default_rng(again), np.array(indices))
        out.append(suite.step(truth))
    return out


def assert_same_measurements(got: list, expected: list, rows, expected_rows=slice(None)):
    """Each field of ``got``'s gimbals ``rows`` equals that of ``expected``'s ``expected_rows``."""
    for field in dataclasses.fields(Measurement):
        np.testing.assert_array_equal(
            np.array([getattr(m, field.name)[rows] for m in got]),
            np.array([getattr(m, field.name)[expected_rows] for m in expected]),
            err_msg=field.name,
        )


SUITE_SPECS = {"mpu6050": load_preset("mpu6050"), "every-term": every_term_suite()}


@pytest.mark.parametrize("spec", SUITE_SPECS.values(), ids=SUITE_SPECS.keys())
def test_a_suite_gimbal_restarted_alone_is_a_batch_of_one(spec):
    rng = np.random.default_rng(1)
    truths = [make_truth(5, rng, t / FS) for t in range(max(RESTARTS) + AFTER)]
    out = suite_run(spec, truths, restarts=RESTARTS)
    for t, ([i], seed) in RESTARTS.items():
        alone = suite_run(spec, [truth_rows(x, [i]) for x in truths[t : t + AFTER]], seed)
        assert_same_measurements(out[t : t + AFTER], alone, [i])


def test_gimbals_restarted_together_get_what_a_batch_of_them_gets_in_index_order():
    spec = every_term_suite()
    rng = np.random.default_rng(1)
    truths = [make_truth(5, rng, t / FS) for t in range(777 + AFTER)]
    out = suite_run(spec, truths, restarts={777: ([3, 1], 7)})
    pair = suite_run(spec, [truth_rows(x, [3, 1]) for x in truths[777:]], 7)
    assert_same_measurements(out[777:], pair, [3, 1])


@pytest.mark.parametrize("spec", SUITE_SPECS.values(), ids=SUITE_SPECS.keys())
def test_changing_the_generator_of_gimbal_0_leaves_the_others_unchanged(spec):
    rng = np.random.default_rng(1)
    truths = [make_truth(4, rng, t / FS) for t in range(AFTER)]
    # gimbal 0 restarted from another generator before any sample is taken
    changed = suite_run(spec, truths, restarts={0: ([0], 7)})
    unchanged = suite_run(spec, truths)
    assert_same_measurements(changed, unchanged, slice(1, None), slice(1, None))
    assert not np.array_equal(changed[0].gyro[0], unchanged[0].gyro[0])


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"angle_random_walk": -1.0}, "angle_random_walk = -1.0 is negative"),
        ({"rate_random_walk": math.nan}, "rate_random_walk = nan is not finite"),
        ({"bias_instability": 1e-3}, "bias_instability_band .* is empty"),
        ({"bias_instability": 1e-3, "bias_instability_band": (5.0, 2.0)}, "is empty"),
        ({"bias": (1.0, 2.0)}, "bias = .* list of 3"),
        ({"misalignment": 0.01}, "nonzero scalar"),
        ({"scale_factor_error": -1.5}, "must be > -1"),
        ({"range": -2.0}, "range = -2.0 must be ≥ 0"),
        ({"lsb": 2.0, "range": 1.0}, "lsb = 2.0 must be smaller"),
    ],
)
def test_bad_specs_name_the_key_and_value(changes, message):
    with pytest.raises(SpecError, match=message):
        GyroSpec(**changes)


def test_bad_rates_and_records_are_refused():
    with pytest.raises(SpecError, match=r"output_rate = 300.0 Hz must divide"):
        GyroModel(GyroSpec(output_rate=300.0)).reset(1, 1000.0, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"below the input Nyquist"):
        GyroModel(GyroSpec(bandwidth=600.0)).reset(1, 1000.0, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"whole number of input ticks"):
        GyroModel(GyroSpec(delay=0.0015)).reset(1, 1000.0, np.random.default_rng(0))
    flicker = GyroSpec(bias_instability=1e-3, bias_instability_band=(0.001, 100.0))
    with pytest.raises(SpecError, match=r"at least 2 samples"):
        simulate_static(flicker, 1000.0, 200.0, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"reaches beyond the record"):
        simulate_static(flicker, 10_000.0, 50.0, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"must divide the input rate"):
        SensorSuite(SensorSuiteSpec(accelerometer=AccelerometerSpec(output_rate=700.0)), 1000.0)


def test_datasheet_tables_refuse_unknown_and_ambiguous_keys():
    with pytest.raises(SpecError, match=r"unknown key 'arw_dps'.*arw_deg_per_sqrt_h"):
        spec_from_datasheet(GyroSpec, {"arw_dps": 1.0})
    with pytest.raises(SpecError, match=r"both set GyroSpec.angle_random_walk"):
        spec_from_datasheet(
            GyroSpec, {"arw_deg_per_sqrt_h": 0.1, "noise_density_dps_per_sqrt_hz": 1}
        )
    with pytest.raises(SpecError, match=r"must be given together"):
        spec_from_datasheet(GyroSpec, {"white_noise_variance_dps2": 1.0})
    with pytest.raises(SpecError, match=r"unknown key.*for a sensor preset"):
        SensorSuiteSpec.from_mapping({"gyroscope": {}})
    with pytest.raises(SpecError, match=r"unknown sensor preset 'mpu9250'; available: .*mpu6050"):
        load_preset("mpu9250")


def test_datasheet_units_convert_as_the_adis16470_data_sheet_states():
    # ADIS16470 data sheet: rate noise density 0.008 °/s/√Hz and angle random walk 0.34 °/√h
    spec = spec_from_datasheet(GyroSpec, {"noise_density_dps_per_sqrt_hz": 0.008})
    assert spec.angle_random_walk / DEG * 60 == pytest.approx(0.34, abs=0.005)
    spec = spec_from_datasheet(
        GyroSpec,
        {
            "bias_instability_deg_per_h": 8.0,
            "sensitivity_lsb_per_dps": 10.0,
            "bias_instability_band_s": [1, 100],
        },
    )
    assert spec.bias_instability == pytest.approx(8 * DEG / 3600)
    assert spec.lsb == pytest.approx(0.1 * DEG)
    accel = spec_from_datasheet(AccelerometerSpec, {"noise_density_ug_per_sqrt_hz": 400.0})
    assert accel.velocity_random_walk == pytest.approx(400e-6 * G / math.sqrt(2))


# ---------------------------------------------------------------- presets


def test_every_shipped_preset_loads():
    names = available_presets()
    assert {
        "ideal",
        "white",
        "paper-sim",
        "paper-experiment",
        "mpu6050",
        "icm42688p",
        "icm20602",
        "adis16470",
        "adis16505-1",
    } <= set(names)
    for name in names:
        spec = load_preset(name)
        assert spec.description
        SensorSuite(spec, 1000.0)


@pytest.mark.parametrize(
    ("name", "gyro_variance", "gyro_mean", "alpha_variance", "alpha_mean"),
    [("paper-sim", 1.0, 0.5, 5.0, 1.0), ("paper-experiment", 0.323, 0.45, 176.0, 1.0)],
)
def test_paper_presets_reproduce_the_papers_noise(
    name, gyro_variance, gyro_mean, alpha_variance, alpha_mean
):
    suite = SensorSuite(load_preset(name), 1000.0)
    suite.reset(8, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    truth = make_truth(8, rng)
    zero = dataclasses.replace(
        truth, imu_rate=np.zeros((8, 3)), accel_specific_force=np.zeros((8, 2, 2, 3))
    )
    gyro, alpha = [], []
    geometry = SensorGeometry(pair_distance=np.array([0.05, 0.05]))
    for _ in range(2500):
        m = suite.step(zero)
        gyro.append(m.axis_rates())
        alpha.append(pair_angle_and_acceleration(m.accel_pairs, geometry)[1])
    gyro, alpha = np.array(gyro) / DEG, np.array(alpha) / DEG
    assert np.var(gyro) == pytest.approx(gyro_variance, rel=0.04)
    assert np.mean(gyro) == pytest.approx(gyro_mean, abs=0.01 * math.sqrt(gyro_variance))
    assert np.var(alpha) == pytest.approx(alpha_variance, rel=0.04)
    assert np.mean(alpha) == pytest.approx(alpha_mean, abs=0.01 * math.sqrt(alpha_variance))


# datasheet figures, typed here from the data sheets (not read from the preset files)
DATASHEET_FIGURES = {
    "mpu6050": {"gyro_density": 0.005, "accel_density": 400.0},
    "icm42688p": {"gyro_density": 0.0028, "accel_density": 70.0},
    "icm20602": {"gyro_density": 0.004, "accel_density": 100.0},
    "adis16470": {"gyro_density": 0.008, "gyro_b": 8.0, "accel_b": 13.0},
    "adis16505-1": {"gyro_arw": 0.13, "gyro_b": 2.3, "accel_b": 26.5e-6 / G * 1e6},
}


@pytest.mark.parametrize("name", sorted(DATASHEET_FIGURES))
def test_datasheet_presets_read_back_their_figures(name):
    """A long record at 10 Hz (the part's filter and ODR removed) gives N and B back."""
    figures = DATASHEET_FIGURES[name]
    suite = load_preset(name)
    for sensor, spec in (("gyro", suite.gyro), ("accelerometer", suite.accelerometer)):
        slow = dataclasses.replace(spec, bandwidth=0.0, output_rate=0.0, lsb=0.0)
        record = simulate_static(slow, 10.0, 20_000.0, np.random.default_rng(8))[:, 0]
        values = analyse(record, 10.0)[0].fit.datasheet(sensor)
        prefix = "gyro" if sensor == "gyro" else "accel"
        density_key = (
            "noise_density_dps_per_sqrt_hz"
            if sensor == "gyro"
            else ("noise_density_ug_per_sqrt_hz")
        )
        b_key = "bias_instability_deg_per_h" if sensor == "gyro" else "bias_instability_ug"
        if f"{prefix}_density" in figures:
            assert values[density_key] == pytest.approx(figures[f"{prefix}_density"], rel=0.05)
        if f"{prefix}_arw" in figures:
            assert values["arw_deg_per_sqrt_h"] == pytest.approx(figures["gyro_arw"], rel=0.05)
        if f"{prefix}_b" in figures:
            assert values[b_key] == pytest.approx(figures[f"{prefix}_b"], rel=0.2)


@pytest.mark.parametrize("name", ["mpu6050", "icm42688p", "icm20602"])
def test_noise_density_survives_the_parts_filter_and_lsb(name):
    # the long-term terms are left out: their band would not fit a 30 s record
    spec = dataclasses.replace(load_preset(name).gyro, bias_instability=0.0, rate_random_walk=0.0)
    record = simulate_static(spec, 1000.0, 30.0, np.random.default_rng(9))[:, 0]
    fit = analyse(record, 1000.0, terms="N", tau_range=(10 / spec.bandwidth, 0.5))[0].fit
    density = fit.datasheet("gyro")["noise_density_dps_per_sqrt_hz"]
    assert density == pytest.approx(DATASHEET_FIGURES[name]["gyro_density"], rel=0.05)


# ---------------------------------------------------------------- the suite


def test_ideal_suite_returns_the_truth():
    suite = SensorSuite(load_preset("ideal"), 1000.0)
    suite.reset(3, np.random.default_rng(0))
    truth = make_truth(3, np.random.default_rng(1), t=0.25)
    m = suite.step(truth)
    np.testing.assert_array_equal(m.gyro, truth.imu_rate)
    np.testing.assert_array_equal(m.accel_pairs, truth.accel_specific_force[..., 0])
    np.testing.assert_array_equal(m.encoder, truth.joint_angle)
    np.testing.assert_array_equal(m.time, truth.time)


def test_suite_encoder_pair_bias_and_independent_accelerometers():
    spec = SensorSuiteSpec(
        accelerometer=AccelerometerSpec(velocity_random_walk=1e-4),
        encoder_resolution=0.01,
        pair_bias=(0.0, 0.002),
    )
    suite = SensorSuite(spec, 1000.0)
    suite.reset(2, np.random.default_rng(0))
    truth = make_truth(2, np.random.default_rng(1))
    truth = dataclasses.replace(truth, accel_specific_force=np.zeros((2, 2, 2, 3)))
    pairs = np.array([suite.step(truth).accel_pairs for _ in range(4000)])
    np.testing.assert_allclose(
        suite.step(truth).encoder, np.round(truth.joint_angle / 0.01) * 0.01
    )
    np.testing.assert_allclose(pairs.mean(axis=0)[:, 1], [[0.002, -0.002]] * 2, atol=3e-4)
    members = pairs.reshape(4000, 8)
    correlation = np.corrcoef(members.T) - np.eye(8)
    assert np.max(np.abs(correlation)) < 0.06
    with pytest.raises(SpecError, match=r"batch 3"):
        suite.step(make_truth(3, np.random.default_rng(2)))


def test_suite_partial_reset_restarts_only_the_chosen_gimbals():
    spec = load_preset("mpu6050")
    a, b = SensorSuite(spec, 1000.0), SensorSuite(spec, 1000.0)
    a.reset(3, np.random.default_rng(5))
    b.reset(3, np.random.default_rng(5))
    truth = make_truth(3, np.random.default_rng(6))
    for _ in range(10):
        a.step(truth), b.step(truth)
    b.reset(3, np.random.default_rng(7), indices=np.array([1]))
    ma, mb = a.step(truth), b.step(truth)
    np.testing.assert_array_equal(ma.gyro[[0, 2]], mb.gyro[[0, 2]])
    np.testing.assert_array_equal(ma.accel_pairs[[0, 2]], mb.accel_pairs[[0, 2]])
    assert not np.array_equal(ma.gyro[1], mb.gyro[1])


# ---------------------------------------------------------------- the row kernels


def latest_output(ticks: int, decimation: int) -> np.ndarray:
    """The tick whose sample each tick k outputs: the last m ≤ k with m mod D = D − 1
    (the last tick of each output period), 0 before the first."""
    k = np.arange(ticks)
    latest = k - (k + 1) % decimation
    return np.where(latest >= 0, latest, 0)


@pytest.mark.parametrize("delay_ticks", [0, 3])
def test_decimation_outputs_the_boxcar_mean_at_each_periods_last_tick(delay_ticks):
    """At D = 4 without a bandwidth: x_k = mean(u_{k−3..k}) (u_j = u_0 before the start),
    output x_m at the last tick m of each period, held; then a delay of L ticks."""
    fs, d, ticks = 1000.0, 4, 40
    gyro = GyroModel(GyroSpec(output_rate=fs / d, delay=delay_ticks / fs))
    gyro.reset(2, fs, np.random.default_rng(0))
    u = (np.arange(ticks) + 1.0)[None, :, None] ** 2 * np.array(
        [[[1e-3, -2e-3, 5e-4]], [[3.0, 1.0, -1.0]]]
    )
    padded = np.concatenate([np.repeat(u[:, :1], d - 1, axis=1), u], axis=1)
    mean = np.mean([padded[:, j : j + ticks] for j in range(d)], axis=0)
    held = mean[:, latest_output(ticks, d)]
    expected = held[:, np.maximum(np.arange(ticks) - delay_ticks, 0)]
    np.testing.assert_allclose(gyro.run(u), expected, rtol=1e-13)


def test_angle_quantization_adds_the_difference_of_the_angle_errors_over_a_period():
    """y_k = x_k + (e_k − e_{k−D})·f_o at the output ticks (held between), with e the
    model's angle-error stream (its samples read from kernel_state before the run)."""
    fs, d, ticks, q = 1000.0, 2, 30, 1e-4
    gyro = GyroModel(GyroSpec(quantization=q, output_rate=fs / d))
    gyro.reset(3, fs, np.random.default_rng(4))
    gyro.ensure(ticks)
    state = gyro.kernel_state()
    start = int(state.angle_noise.position[0])
    future = state.angle_noise.buffer[:, start : start + ticks].copy()
    # e_{−D} … e_{−1}, drawn at reset, then e_0 …: e_k at index k + D
    angle = np.concatenate([state.angle_history.copy(), future], axis=1)
    sample = (angle[:, d:] - angle[:, :-d]) * (fs / d)
    out = gyro.run(np.zeros((3, ticks, 3)))
    np.testing.assert_allclose(out, sample[:, latest_output(ticks, d)], rtol=1e-14, atol=0)
    assert np.std(out) == pytest.approx(q * math.sqrt(2) * fs / d, rel=0.5)


def test_the_encoders_round_to_the_resolution():
    spec = SensorSuiteSpec(encoder_resolution=1e-3)
    suite = SensorSuite(spec, 1000.0)
    suite.reset(1, np.random.default_rng(0))
    truth = make_truth(1, np.random.default_rng(0))
    angles = np.array([[0.0125, -0.0135]])  # halfway: to even, as np.round
    measured = suite.step(dataclasses.replace(truth, joint_angle=angles)).encoder
    np.testing.assert_allclose(measured, [[0.012, -0.014]], rtol=1e-12)


def every_option_suite() -> SensorSuiteSpec:
    """:func:`every_term_suite` with decimation, delay and angle quantization in both parts."""
    spec = every_term_suite()
    options = {"output_rate": 250.0, "delay": 0.002, "quantization": 1e-5}
    return dataclasses.replace(
        spec,
        gyro=dataclasses.replace(spec.gyro, **options),
        accelerometer=dataclasses.replace(spec.accelerometer, **options),
    )


def test_a_batch_of_b_equals_b_batch_1_runs_bit_for_bit():
    """Every option on; gimbal i reset from its own generator (as the loop does) gives
    what a batch of one reset from that generator gives."""
    spec, batch, ticks = every_option_suite(), 3, 1100
    rng = np.random.default_rng(2)
    truths = [make_truth(batch, rng, t / FS) for t in range(ticks)]
    together = SensorSuite(spec, FS)
    together.reset(batch, np.random.default_rng(0))
    for i in range(batch):
        together.reset(batch, np.random.default_rng(10 + i), np.array([i]))
    out = [together.step(truth) for truth in truths]
    for i in range(batch):
        alone = suite_run(spec, [truth_rows(x, [i]) for x in truths], seed=10 + i)
        assert_same_measurements(out, alone, [i])


def test_the_row_kernel_run_gimbal_after_gimbal_equals_the_suite_stepped_together():
    """The fast path's use: ensure(n), then suite_row for each gimbal, each at its own
    tick (one gimbal's n ticks, then the next's); equal to suite.step bit for bit."""
    spec, batch, ticks = every_option_suite(), 2, 1100
    rng = np.random.default_rng(3)
    truths = [make_truth(batch, rng, t / FS) for t in range(ticks)]
    expected = suite_run(spec, truths, seed=5)
    suite = SensorSuite(spec, FS)
    suite.reset(batch, np.random.default_rng(5))
    suite.ensure(ticks)
    state = suite.kernel_state()
    gyro, pairs, encoder = (np.empty((ticks, batch, *shape)) for shape in ((3,), (2, 2), (2,)))
    reading = np.empty(3)
    for i in range(batch):
        for t, truth in enumerate(truths):
            status = suite_row(
                state,
                i,
                truth.imu_rate[i],
                truth.imu_specific_force[i],
                truth.accel_specific_force[i].reshape(4, 3),
                truth.joint_angle[i],
                gyro[t, i],
                pairs[t, i],
                encoder[t, i],
                reading,
            )
            assert status == OK
    for name, got in (("gyro", gyro), ("accel_pairs", pairs), ("encoder", encoder)):
        want = np.array([getattr(m, name) for m in expected])
        np.testing.assert_array_equal(got, want, err_msg=name)


def test_the_row_kernel_hands_over_untouched_when_no_noise_sample_is_ready():
    suite = SensorSuite(load_preset("mpu6050"), FS)
    suite.reset(1, np.random.default_rng(0))
    state = suite.kernel_state()  # before any ensure(): no sample generated yet
    truth = make_truth(1, np.random.default_rng(1))
    out = [np.zeros(3), np.zeros((2, 2)), np.zeros(2), np.zeros(3)]
    status = suite_row(
        state,
        0,
        truth.imu_rate[0],
        truth.imu_specific_force[0],
        truth.accel_specific_force[0].reshape(4, 3),
        truth.joint_angle[0],
        *out,
    )
    assert status == HAND_OVER
    assert state.gyro.tick[0] == 0 and state.gyro.fresh[0]
    assert not np.any(out[0]) and not np.any(state.accelerometers.tick)
    assert suite.ensure(1)  # the refill replaced the buffers: kernel_state() again
