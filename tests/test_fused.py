"""The fused tick (gimbal_sim.fused) against the general ClosedLoop.step.

Both engines run the same compiled row kernels of every stage
(:mod:`gimbal_sim.kernels`), the general one stage by stage, the fused one composed:
so over 2000 ticks of the default scenario (``envs/sway.toml``), at batch 1
and at batch 3 with a partial reset of gimbal 1 midway (the sensors' start-up
after it, noise-buffer refills in between), every Tick array must be equal,
bit for bit. Besides Sway, its variants (a frozen Kalman gain, PID with
conditional anti-windup, PI without, no secant) and other shipped scenarios
(a random-vibration carrier; a rate command with the paper's sensors and no
carrier motion), and the stages and options the fused path once refused (the
low-pass filter, the DOB controller, decimating, delayed and angle-quantized
sensors).

Then what the fused path promises beside: each gimbal of a batch runs as a
batch-1 fused loop bit for bit (a partial reset included); stages without
kernels are refused by name when the loop is built; a divergence is flagged
and handed to the general path.
"""

from __future__ import annotations

from dataclasses import fields, replace

import gymnasium
import numpy as np
import pytest

from gimbal_sim.fused import FusedTick
from gimbal_sim.loop import ClosedLoop, LoopSpec, Tick
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.signals import Estimate, Measurement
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


@pytest.mark.parametrize(
    ("batch", "case"), [(1, "sway")] + [(3, case) for case in (*CASES, *SCENARIOS)]
)
def test_fused_equals_general_bit_for_bit(batch, case):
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


def _fused_twin(loop: ClosedLoop, make) -> ClosedLoop:
    """A fused loop of the stages ``make`` builds again (the same kind as ``loop``'s)."""
    again = make()
    parts = (again.plant, again.sensors, again.filter, again.controller, again.carrier)
    return ClosedLoop(*parts, again.command, replace(loop.spec, fused=True))


@pytest.mark.parametrize(
    "make",
    [
        lambda: load_scenario("envs/sway.toml").with_stages(filter="lowpass").build(),
        lambda: load_scenario("envs/sway.toml").with_stages(controller="pi_dob").build(),
        lambda: _with_gyro(output_rate=500.0),
        lambda: _with_gyro(delay=0.002),
        lambda: _with_gyro(quantization=1e-6),
    ],
    ids=["lowpass filter", "DOB controller", "decimating", "delayed", "angle-quantized"],
)
def test_what_the_fused_path_once_refused_runs_bit_for_bit(make):
    """Stages and options the fused tick refused before they had kernels of their own:
    now taken, and equal to the general path bit for bit over 400 ticks."""
    general = make()
    assert FusedTick.supports(general)
    fused_loop = _fused_twin(general, make)
    for each in (general, fused_loop):
        each.reset(2, np.random.default_rng(6))
    for k in range(400):
        expected, got = _arrays(general.step()), _arrays(fused_loop.step())
        for name, value in expected.items():
            assert np.array_equal(got[name], value, equal_nan=True), (k, name)


def test_fused_step_with_torque_and_rate_offset():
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
def test_a_fused_env_steps_as_the_general_env_bit_for_bit(env_id):
    """``gymnasium.make(id, fused=True)``: both engines run the same outcome kernel, so
    every observation, reward, termination and info entry equals the general environment's,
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


def test_a_fused_envs_last_tick_is_the_general_ones_and_made_only_while_it_is_the_last():
    """The fused task leaves each tick in the engine's buffers (``FusedTick.advance``)
    and makes ``last_tick`` from them when asked: the general environment's tick bit for
    bit; the buffers' tick is refused once another tick ran over them."""
    envs = [gymnasium.make("gimbal_sim/Sway-v0", fused=fused) for fused in (False, True)]
    for env in envs:
        env.reset(seed=5)
    actions = np.random.default_rng(4).uniform(-1, 1, (60, 2))
    for k, action in enumerate(actions):
        for env in envs:
            env.step(action)
        if k % 7 == 3:
            general, fast = (_arrays(env.unwrapped._task.last_tick) for env in envs)
            assert fast.keys() == general.keys()
            for key, value in general.items():
                np.testing.assert_array_equal(fast[key], value, err_msg=key)
    task = envs[1].unwrapped._task
    envs[1].step(actions[0])
    task.loop.step()  # a tick of the loop's own, over the buffers of the env's last
    with pytest.raises(SpecError, match=r"buffered_tick\(\d+\) after a tick the kernels"):
        _ = task.last_tick
