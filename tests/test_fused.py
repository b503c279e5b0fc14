"""The fused tick (gimbal_sim.fused) against the general ClosedLoop.step.

Two comparisons over 2000 ticks of the default scenario (``envs/sway.toml``),
at batch 1 and at batch 3 with a partial reset of gimbal 1 midway (the
kernels run the sensors' start-up after it, and noise-buffer refills happen
in between):

- bit for bit, with the general path's operations that the kernels compute
  differently swapped for the kernels' (libm's asin, atan2, sin and cos
  instead of NumPy's, whose AVX-512 builds use their own SIMD versions;
  sequential sums instead of BLAS's small matrix products in the Kalman
  filter, the sine sums of the profiles and the truth's angular
  acceleration). Everything else is the same arithmetic in the same order, so
  every Tick array must be equal. Besides Sway, its variants (a frozen Kalman
  gain, PID with conditional anti-windup, PI without, no secant) and the
  other shipped scenarios the kernels support (a random-vibration carrier; a
  rate command with the paper's sensors and no carrier motion);
- as shipped, to a tolerance: those last-bit differences feed back through
  the loop and stay at rounding level, |Δ| ≤ 1e-10·max|x| per field.

Then what the fused path promises beside: each gimbal of a batch runs as a
batch-1 fused loop bit for bit (a partial reset included); stages the
kernels do not implement are refused by name when the loop is built; a
divergence is flagged and handed to the general path.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest

pytest.importorskip("numba", reason="the fused tick needs numba (optional)")

import gymnasium

import gimbal_sim.filters.kalman.filter as kalman_filter
import gimbal_sim.fused as fused
from gimbal_sim.fused import FusedTick
from gimbal_sim.loop import ClosedLoop, LoopSpec, Tick
from gimbal_sim.plant.truth import assemble_truth
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.signals import Estimate, Measurement, SensorGeometry
from gimbal_sim.validation import SpecError

TICKS = 2000


def _arrays(tick: Tick) -> dict[str, np.ndarray]:
    out = {"command": tick.command, "torque_command": tick.torque_command}
    for part in ("truth", "measurement", "estimate"):
        record = getattr(tick, part)
        for f in fields(record):
            value = getattr(record, f.name)
            if value is not None:
                out[f"{part}.{f.name}"] = np.asarray(value)
    return out


CASES = {
    "sway": {},
    # gain_tolerance 1e-2 freezes the Kalman gain at age 64 (Sway's 1e-9 has not frozen
    # by age 60 000): the frozen gain, and after the partial reset ages on both sides
    "sway, frozen gain": {"filter": {"type": "kalman", "gain_tolerance": 1e-2}},
    "sway, pid, conditional anti-windup, no secant": {
        "controller": {
            "type": "pid",
            "kp": [1.74, 0.454],
            "ki": [54.7, 14.3],
            "kd": [2e-3, 5e-4],
            "anti_windup": "conditional",
            "derivative_on": "error",
            "secant_compensation": False,
        }
    },
    "sway, pi without anti-windup": {
        "controller": {
            "type": "pi",
            "kp": [1.74, 0.454],
            "ki": [54.7, 14.3],
            "anti_windup": "none",
        }
    },
}
"""Sway and variants: stage options the kernels take different branches for."""

SCENARIOS = ("vibration", "paper-dynamic", "torque-stabilize")
"""Shipped scenarios the kernels support beside Sway: a random-vibration carrier; a rate
command profile with the paper's sensors; sines and a random vibration in one carrier
(component weights of different memory layouts)."""


def _scenario(case: str):
    if case in SCENARIOS:
        return load_scenario(f"envs/{case}.toml")
    return load_scenario("envs/sway.toml").with_stages(**CASES[case])


def _both(scenario) -> tuple[ClosedLoop, ClosedLoop]:
    """A general and a fused loop of one scenario."""
    general, loop = scenario.build(), replace(scenario, fused=True).build()
    assert not general.spec.fused and loop.spec.fused
    return general, loop


def _run_both(batch: int, case: str = "sway") -> list[tuple[dict, dict]]:
    """Per tick, (general, fused) Tick arrays of two loops of the same scenario and seeds."""
    loops = _both(_scenario(case))
    for each in loops:
        each.reset(batch, np.random.default_rng(12))
    pairs = []
    for k in range(TICKS):
        if k == TICKS // 2 and batch > 1:
            for each in loops:
                each.reset(batch, np.random.default_rng(7), indices=np.array([1]))
        pairs.append(tuple(_arrays(each.step()) for each in loops))
    return pairs


def _sequential(x: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """x @ matrix per row (B, n) @ (n, m) as the kernels sum: k = 0, 1, ... from 0.0.

    Each element is the kernels' chain ((0.0 + x₀m₀) + x₁m₁) + ...: the products are
    single IEEE multiplications and ``np.add.accumulate`` adds strictly left to right
    (no pairwise or fused multiply-add), so this gives the bits of the scalar loop
    without its B·n·m Python steps (the random-vibration carrier sums hundreds of sines).
    """
    products = x[:, :, None] * matrix[None, :, :]
    start = np.zeros((x.shape[0], 1, matrix.shape[1]))
    return np.add.accumulate(np.concatenate([start, products], axis=1), axis=1)[:, -1]


def _libm_pair_angle(accel_pairs: np.ndarray, geometry: SensorGeometry):
    plus, minus = accel_pairs[..., 0], accel_pairs[..., 1]
    alpha = (plus - minus) / (2.0 * geometry.pair_distance)
    sine = (plus + minus) * (-0.5 / geometry.gravity)
    angle = np.vectorize(math.asin)(np.minimum(np.maximum(sine, -1.0), 1.0))
    angle[..., 0] = np.nan
    return angle, alpha


def _libm_truth(columns, rows: np.ndarray, qacc: np.ndarray, time: np.ndarray):
    axes = rows[:, columns["axes"]].reshape(-1, 3, 3)
    angacc = rows[:, columns["angacc"]]
    angular_acceleration = np.stack(
        [_sequential(axes[i], angacc[i, :, None])[:, 0] for i in range(rows.shape[0])]
    )
    los = np.array(
        [[math.atan2(a[0, 1], a[0, 0]), -math.asin(min(max(a[0, 2], -1.0), 1.0))] for a in axes]
    )
    return assemble_truth(columns, rows, qacc, time, angular_acceleration, los.reshape(-1, 2))


def _libm_sine_sum(t: np.ndarray, weights: np.ndarray, omega: np.ndarray):
    """``sine_sum`` with libm's sin and cos and sequential sums (B, T = 1 only)."""
    rows = []
    for i in range(t.shape[0]):
        wt = [t[i] * w for w in omega]
        basis = np.array([[math.sin(v) for v in wt] + [math.cos(v) for v in wt]])
        rows.append(_sequential(basis, weights[i if weights.shape[0] > 1 else 0])[0])
    out = np.array(rows).reshape(t.shape[0], 3, -1)
    return out[:, 0], out[:, 1], out[:, 2]


@pytest.fixture
def kernel_arithmetic(monkeypatch):
    """The general path with libm's asin, atan2, sin, cos and sequential sums, as the
    kernels compute."""
    import gimbal_sim.plant.gimbal_plant as plant
    from gimbal_sim.profiles import periodic, random_vibration

    monkeypatch.setattr(periodic, "sine_sum", _libm_sine_sum)
    monkeypatch.setattr(random_vibration, "sine_sum", _libm_sine_sum)

    monkeypatch.setattr(kalman_filter, "pair_angle_and_acceleration", _libm_pair_angle)
    monkeypatch.setattr(kalman_filter, "rowwise", _sequential)
    monkeypatch.setattr(
        kalman_filter,
        "apply_gains",
        lambda gains, v: np.stack(
            [_sequential(v[i : i + 1], gains[i].T)[0] for i in range(len(v))]
        ),
    )
    monkeypatch.setattr(plant, "plant_truth", _libm_truth)


@pytest.mark.parametrize(
    ("batch", "case"), [(1, "sway")] + [(3, case) for case in (*CASES, *SCENARIOS)]
)
def test_fused_equals_general_bit_for_bit_with_the_same_operations(kernel_arithmetic, batch, case):
    for k, (general, fast) in enumerate(_run_both(batch, case)):
        for name, expected in general.items():
            assert np.array_equal(fast[name], expected, equal_nan=True), (k, name)


@pytest.mark.parametrize(
    ("batch", "case"), [(1, "sway"), (3, "sway"), *((3, c) for c in SCENARIOS)]
)
def test_fused_matches_general_to_rounding(batch, case):
    pairs = _run_both(batch, case)
    for name in pairs[0][0]:
        expected = np.stack([g[name] for g, _ in pairs])
        got = np.stack([f[name] for _, f in pairs])
        if expected.dtype == bool:
            assert np.array_equal(got, expected), name
            continue
        assert np.array_equal(np.isnan(got), np.isnan(expected)), name
        scale = np.nanmax(np.abs(expected), initial=0.0)
        error = np.nanmax(np.abs(got - expected), initial=0.0)
        assert error <= 1e-10 * scale, (name, error, scale)


def test_each_gimbal_of_a_fused_batch_runs_as_a_fused_loop_of_its_own():
    """Gimbal i of a batch of 3, reset with its own Generator (as a vector environment
    does), and partially reset midway, equals a batch-1 fused loop given the same
    Generators, bit for bit: the kernels compute every row alone."""
    scenario = replace(load_scenario("envs/sway.toml"), fused=True)
    seeds, again = [11, 12, 13], 14
    batch = scenario.build()
    batch.reset(3, [np.random.default_rng(s) for s in seeds])
    singles = [scenario.build() for _ in seeds]
    for single, seed in zip(singles, seeds, strict=True):
        single.reset(1, [np.random.default_rng(seed)])
    for k in range(1500):
        if k == 700:
            batch.reset(3, [np.random.default_rng(again)], indices=np.array([1]))
            singles[1].reset(1, [np.random.default_rng(again)])
        together = _arrays(batch.step())
        for i, single in enumerate(singles):
            for name, value in _arrays(single.step()).items():
                assert np.array_equal(together[name][i : i + 1], value, equal_nan=True), (k, i)


def test_a_divergence_is_flagged_and_the_others_run_on():
    """As ``test_loop``'s test of the general path: a gimbal started at an absurd rate
    diverges on its first step, is frozen (NaN truth, zero torque), and the others run
    as they do when nothing diverges (to rounding: the general path runs the batch's
    ticks from then on)."""
    start = np.zeros((3, 2))
    wild = start.copy()
    wild[1] = 1e9
    runs = []
    for joint_rate in (start, wild):
        loop = replace(load_scenario("sway"), fused=True).build(on_divergence="flag")
        loop.reset(3, np.random.default_rng(4), joint_rate=joint_rate)
        runs.append([loop.step() for _ in range(200)])
    assert loop.diverged.tolist() == [False, True, False]
    calm, broken = runs
    for a, b in zip(calm, broken, strict=True):
        np.testing.assert_allclose(b.truth.imu_rate[[0, 2]], a.truth.imu_rate[[0, 2]], 1e-9)
        np.testing.assert_allclose(b.torque_command[[0, 2]], a.torque_command[[0, 2]], 1e-9)
    assert np.isnan(broken[-1].truth.imu_rate[1]).all()
    assert (broken[-1].torque_command[1] == 0).all()


class _UserFilter:
    """A user's filter: the gyro rates, unfiltered (the Filter protocol, nothing shipped)."""

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None:
        pass

    def step(self, measurement: Measurement) -> Estimate:
        return Estimate(rate=measurement.axis_rates())


def _sway() -> ClosedLoop:
    return load_scenario("envs/sway.toml").build()


def _with_filter(filt, fused: bool) -> ClosedLoop:
    shipped = _sway()
    return ClosedLoop(
        shipped.plant,
        shipped.sensors,
        filt,
        shipped.controller,
        shipped.carrier,
        shipped.command,
        LoopSpec(fused=fused),
    )


def test_a_user_filter_is_refused_by_name_when_fused_and_runs_on_the_general_path():
    with pytest.raises(SpecError, match=r"fused = True is refused: filter _UserFilter.*false"):
        _with_filter(_UserFilter(), fused=True)
    loop = _with_filter(_UserFilter(), fused=False)
    loop.reset(1, np.random.default_rng(0))
    for _ in range(3):
        tick = loop.step()
    np.testing.assert_array_equal(tick.estimate.rate, tick.measurement.axis_rates())


def test_a_stage_replaced_after_a_fused_loop_was_built_is_refused():
    loop = replace(load_scenario("sway"), fused=True).build()
    loop.reset(1, np.random.default_rng(0))
    loop.filter = _UserFilter()
    with pytest.raises(SpecError, match="filter was replaced"):
        loop.step()


def _with_gyro(**changes) -> ClosedLoop:
    """Sway with its gyro spec changed."""
    shipped = _sway()
    spec = shipped.sensors.spec
    sensors = SensorSuite(
        replace(spec, gyro=replace(spec.gyro, **changes)), shipped.sensors.physics_rate
    )
    return ClosedLoop(
        shipped.plant,
        sensors,
        shipped.filter,
        shipped.controller,
        shipped.carrier,
        shipped.command,
        shipped.spec,
    )


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda: load_scenario("envs/sway.toml").with_stages(filter="lowpass").build(), "filter"),
        (
            lambda: load_scenario("envs/sway.toml").with_stages(controller="pi_dob").build(),
            "controller",
        ),
        (lambda: _with_gyro(output_rate=500.0), "decimates"),
        (lambda: _with_gyro(delay=0.002), "delay"),
        (lambda: _with_gyro(quantization=1e-6), "quantization"),
    ],
)
def test_supports_refuses_what_the_kernels_do_not_implement(make, reason):
    loop = make()
    assert not FusedTick.supports(loop)
    assert reason in FusedTick.refusal(loop)
    with pytest.raises(SpecError, match=f"fused = True is refused: .*{reason}"):
        FusedTick(loop)


def test_without_numba_a_fused_loop_is_refused_with_the_extra_to_install(monkeypatch):
    monkeypatch.setattr(fused._numba, "numba_available", lambda: False)
    with pytest.raises(
        SpecError, match=r"numba is not installed \(pip install 'gimbal_sim\[fast\]'"
    ):
        replace(load_scenario("sway"), fused=True).build()


def test_fused_step_with_torque_and_rate_offset(kernel_arithmetic):
    """An agent's torque or rate offset and a partial reset: bit for bit as the general."""
    general, loop = _both(load_scenario("envs/sway.toml"))
    for each in (general, loop):
        each.reset(2, np.random.default_rng(3))
    actions = np.random.default_rng(4).normal(size=(600, 2, 2))
    for k, action in enumerate(actions):
        if k == 300:
            for each in (general, loop):
                each.reset(2, np.random.default_rng(5), indices=np.array([0]))
        kind = {"torque": 0.05 * action} if k % 2 else {"rate_offset": 0.01 * action}
        expected, got = _arrays(general.step(**kind)), _arrays(loop.step(**kind))
        for name, value in expected.items():
            assert np.array_equal(got[name], value, equal_nan=True), (k, name)


def test_a_fused_run_records_what_the_general_run_records():
    """``ClosedLoop.run`` (what ``gimbal-sim run --fused`` calls) through the fused tick:
    every recorded array, to rounding."""
    general, fused_loop = _both(load_scenario("envs/sway.toml"))
    expected, got = (
        each.run(0.5, 2, np.random.default_rng(8)).arrays for each in (general, fused_loop)
    )
    assert got.keys() == expected.keys()
    for name, value in expected.items():
        if value.dtype == bool:
            assert np.array_equal(got[name], value), name
            continue
        scale = np.abs(value).max(initial=0.0)
        assert np.abs(got[name] - value).max(initial=0.0) <= 1e-10 * scale, name


def test_fused_must_be_a_boolean_where_a_user_gives_it():
    with pytest.raises(SpecError, match=r"fused = 'yes' is not a boolean; allowed: true, false"):
        replace(load_scenario("sway"), fused="yes")
    with pytest.raises(SpecError, match=r"fused = 1 is not a boolean"):
        LoopSpec(fused=1)


@pytest.mark.parametrize("env_id", ["gimbal_sim/Sway-v0", "gimbal_sim/TorqueStabilize-v0"])
def test_a_fused_env_steps_as_the_general_env_bit_for_bit_with_the_same_operations(
    kernel_arithmetic, env_id
):
    """``gymnasium.make(id, fused=True)``: the observation and reward come from a kernel
    too; with the general path's asin, sin, cos and sums swapped for the kernels', every
    observation, reward, termination and info entry equals the general environment's,
    across its resets (TorqueStabilize drives a gimbal into the stop)."""
    envs = [gymnasium.make(env_id, fused=fused, max_episode_steps=300) for fused in (False, True)]
    results = [env.reset(seed=3) for env in envs]
    np.testing.assert_array_equal(results[0][0], results[1][0])
    actions = np.random.default_rng(2).uniform(-1, 1, (900, 2)).astype(np.float32)
    resets = 0
    for action in actions:
        general, fast = (env.step(action) for env in envs)
        for got, expected in zip(fast[:4], general[:4], strict=True):
            np.testing.assert_array_equal(got, expected)
        assert fast[4].keys() == general[4].keys()
        for key, value in general[4].items():
            np.testing.assert_array_equal(fast[4][key], value, err_msg=key)
        if general[2] or general[3]:
            resets += 1
            for env in envs:
                env.reset()
    assert resets >= 2
