"""The environment rows of ``gimbal-sim bench``: what a step costs against the physics floor.

In one process, one after the other (read the ratios; the machine is shared):

=================================  ===================================================
row                                what is timed, per control tick
=================================  ===================================================
``mj_step loop``                   a bare Python loop of ``mujoco.mj_step`` (setting
                                   ``ctrl``) replaying the default scenario's own
                                   physics: the floor at one gimbal; at N, gimbal
                                   after gimbal (one thread: MuJoCo's step holds
                                   the GIL), per gimbal-tick
``mujoco.rollout 2 threads``       a persistent ``mujoco.rollout.Rollout`` replaying
                                   the same physics of N gimbals one tick per call,
                                   per gimbal-tick: the floor at N
``Gymnasium wrappers, empty env``  ``gymnasium.make``'s default wrappers around an
                                   environment that does nothing
``ClosedLoop.step``                the default scenario's loop (sensors, Kalman, PI)
``env.step (<filter>)``            ``gymnasium.make("gimbal_sim/Sway-v0")`` with its
                                   default wrappers, per filter
``GimbalVectorEnv``                the native vector env at N gimbals, per gimbal-tick
``SyncVectorEnv``                  N single environments, per gimbal-tick
``InvertedPendulum-v5``            Gymnasium's own, and its bare ``mj_step`` loop
``…, fused``                       the same rows with ``fused = True``: the compiled
                                   tick (:mod:`gimbal_sim.fused`)
``… (field-sway)``                 the floor, the loop and the vector env on the
                                   realistic plant (``FieldSway-v0``: noslip,
                                   Stribeck torque, dcmotor; not fused)
=================================  ===================================================

The floors replay states and controls recorded from the closed loop, so they
do the constraint work the environment's physics does (a model at rest
steps faster). Beside the rows: the function calls per ``env.step`` (as
cProfile counts them, a machine-independent measure of the Python
overhead) and the peak memory (tracemalloc) of an unrecorded episode of the
vector env over a short and a ten-times longer duration: flat means no
per-tick growth.

The Kalman filter's gain schedule is built once per process and model, as
the oldest filter ages (:mod:`gimbal_sim.filters.kalman.schedule`); it is
built ahead for every age the rows reach, untimed, and its cost per age is
reported beside them, so the rows time the steady state of a simulator
that has run before. And the fused tick's start-up: the first tick of a fresh
process, with numba's cache empty (the compile) and warm (loading it).
"""

from __future__ import annotations

import cProfile
import dataclasses
import gc
import os
import pstats
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable

import gymnasium
import mujoco
import numpy as np
from gymnasium.envs.registration import EnvSpec

from gimbal_sim.commands.bench_timing import text_table, timed
from gimbal_sim.env.observation import OBSERVATION_NAMES, observation_space
from gimbal_sim.filters import FILTERS
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, load_scenario

ENV_ID = "gimbal_sim/Sway-v0"
FIELD_SCENARIO = "field-sway"
FIELD_ENV_ID = "gimbal_sim/FieldSway-v0"
"""The realistic plant's rows (``… (field-sway)``)."""


def _per_tick(run: Callable[[int], None], ticks: int, repeat: int) -> float:
    """Median seconds per tick over ``repeat`` blocks of ``ticks``, after a warm-up."""
    return timed(run, ticks, repeat, warm_up=max(1, ticks // 10))


def _row(name: str, batch: int, seconds: float) -> dict:
    return {
        "row": name,
        "batch": batch,
        "us_per_tick": 1e6 * seconds,
        "us_per_gimbal_tick": 1e6 * seconds / batch,
    }


_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS

Physics = tuple[mujoco.MjModel, np.ndarray, np.ndarray]
"""A model, initial states (B, nstate) and controls (B, steps, nu) to replay."""


def scenario_physics(batch: int, ticks: int, scenario: str = DEFAULT_SCENARIO) -> Physics:
    """A scenario's own physics (the default one's unless named): its model, the initial
    states (B, nstate) of ``batch`` gimbals after a reset and their controls (B, ticks, nu)
    over ``ticks`` loop ticks, recorded from the closed loop (untimed).

    The floors replay these, so they step what the environment steps (the
    same states, the same constraint work) without any of the simulator.
    """
    loop = load_scenario(scenario).build()
    loop.reset(batch, np.random.default_rng(0))
    model = loop.plant.model
    start = np.empty((batch, mujoco.mj_stateSize(model, _STATE)))
    for row, data in zip(start, loop.plant.data, strict=True):
        mujoco.mj_getState(model, data, row, _STATE)
    n = loop.substeps
    controls = np.empty((batch, ticks * n, model.nu))
    for k in range(ticks):
        loop.step()
        # the tick's control over each of its physics steps (the loop switches the motors'
        # at the tick's last step; the floor's cost does not depend on which value it holds)
        controls[:, k * n : (k + 1) * n] = np.array([data.ctrl for data in loop.plant.data])[
            :, None
        ]
    return model, start, controls


def resting_physics(env: gymnasium.Env, steps: int) -> Physics:
    """A Gymnasium MuJoCo environment's physics after its reset, with zero controls: what
    its ``env.step`` of a zero action steps."""
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    start = np.empty((1, mujoco.mj_stateSize(model, _STATE)))
    mujoco.mj_getState(model, data, start[0], _STATE)
    return model, start, np.zeros((1, steps, model.nu))


def bare_mj_step(physics: Physics, ticks: int, repeat: int) -> float:
    """A Python loop of ``mj_step`` (with its ``ctrl``) replaying :func:`scenario_physics`,
    gimbal after gimbal each tick: seconds per tick of the whole batch. MuJoCo's Python
    step holds the GIL, so this is the best a single thread can do; the ``ctrl`` views
    are made once, as the plant makes them."""
    model, start, controls = physics
    datas = [mujoco.MjData(model) for _ in start]
    gimbals = [(data, data.ctrl, rows) for data, rows in zip(datas, controls, strict=True)]
    step = mujoco.mj_step
    substeps = controls.shape[1] // ticks  # physics steps per loop tick

    def run(n: int) -> None:
        for data, state in zip(datas, start, strict=True):
            mujoco.mj_setState(model, data, state, _STATE)
        for k in range(n * substeps):
            for data, ctrl, rows in gimbals:
                ctrl[:] = rows[k]
                step(model, data)

    return _per_tick(run, ticks, repeat)


def rollout_floor(physics: Physics, ticks: int, repeat: int) -> float:
    """Seconds per tick of a persistent ``Rollout`` (2 threads) stepping the batch of
    :func:`scenario_physics` one tick per call, as a closed loop would have to."""
    from mujoco import rollout

    model, start, controls = physics
    threads = 2
    datas = [mujoco.MjData(model) for _ in range(threads)]  # one per thread
    models = [model] * len(start)
    substeps = controls.shape[1] // ticks  # physics steps per loop tick
    with rollout.Rollout(nthread=threads) as runner:

        def run(n: int) -> None:
            state = start
            for k in range(n):
                tick = controls[:, k * substeps : (k + 1) * substeps]
                state = runner.rollout(models, datas, state, tick)[0][:, -1]

        return _per_tick(run, ticks, repeat)


class _EmptyEnv(gymnasium.Env):
    """An environment of this one's spaces that does nothing: what Gymnasium's default
    wrappers cost by themselves."""

    def __init__(self) -> None:
        self.observation_space = observation_space(
            np.ones(len(OBSERVATION_NAMES), dtype=np.float32)
        )
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._obs = np.zeros(len(OBSERVATION_NAMES), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._obs.copy(), {}

    def step(self, action):
        return self._obs.copy(), 0.0, False, False, {}


def empty_env() -> gymnasium.Env:
    """:class:`_EmptyEnv` through ``gymnasium.make``, with the wrappers every id gets."""
    spec = EnvSpec("gimbal_sim_bench/Empty-v0", entry_point=_EmptyEnv, max_episode_steps=10**9)
    return gymnasium.make(spec)


def calls_per_step(env, steps: int) -> float:
    """Python and C function calls (as cProfile counts them) per ``env.step``: a measure of
    the per-tick overhead that does not depend on the machine's speed."""
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    profile = cProfile.Profile()
    profile.enable()
    for _ in range(steps):
        env.step(action)
    profile.disable()
    return pstats.Stats(profile).total_calls / steps


def loop_step(loop, ticks: int, repeat: int) -> float:
    """Seconds per ``loop.step()``, each tick dropped as the next comes (kept, 2000 ticks'
    arrays would time the allocator)."""

    def run(n: int) -> None:
        for _ in range(n):
            loop.step()

    return _per_tick(run, ticks, repeat)


def env_step(env, ticks: int, repeat: int) -> float:
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)

    def run(n: int) -> None:
        for _ in range(n):
            env.step(action)

    return _per_tick(run, ticks, repeat)


def env_for(filter_name: str, fused: bool = False) -> gymnasium.Env:
    """``gymnasium.make(ENV_ID)`` with the default scenario's filter replaced by this one."""
    scenario = load_scenario(DEFAULT_SCENARIO)
    if scenario.stage_names()["filter"] != filter_name:
        scenario = scenario.with_stages(filter=filter_name)
    return gymnasium.make(ENV_ID, scenario=scenario, fused=fused)


_FIRST_TICK = """
import time, numpy as np
from dataclasses import replace
from gimbal_sim.scenario.loader import load_scenario
loop = replace(load_scenario({scenario!r}), fused=True).build()
loop.reset(1, np.random.default_rng(0))
start = time.perf_counter()
loop.step()
print(time.perf_counter() - start)
"""


def fused_start() -> dict:
    """Seconds of the first fused tick of the default scenario in a fresh process, with
    an empty numba cache (the kernels' compile) and then with the cache it left."""
    code = _FIRST_TICK.format(scenario=DEFAULT_SCENARIO)
    with tempfile.TemporaryDirectory() as cache:
        environment = {**os.environ, "NUMBA_CACHE_DIR": cache}
        seconds = [
            float(
                subprocess.run(
                    [sys.executable, "-c", code],
                    env=environment,
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout
            )
            for _ in ("cold", "warm")
        ]
    return {"first_tick_empty_cache_s": seconds[0], "first_tick_warm_cache_s": seconds[1]}


def peak_memory(env, steps: int) -> int:
    """Peak traced bytes over an episode of ``steps`` steps (no recording)."""
    gc.collect()
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    tracemalloc.start()
    for _ in range(steps):
        env.step(action)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def build_gain_schedule(ages: int) -> float:
    """Build the default scenario's shared Kalman gain schedule up to ``ages``; the
    seconds it took per age (what a filter older than any before pays once per process)."""
    loop = load_scenario(DEFAULT_SCENARIO).build()
    loop.reset(1, np.random.default_rng(0))
    schedule = loop.filter.schedule
    before, start = schedule.built_through, time.perf_counter()
    schedule.ensure(ages)
    seconds = time.perf_counter() - start
    # a schedule that froze was built only to its frozen age
    return seconds / max(1.0, min(schedule.built_through, ages) - before)


def field_rows(ticks: int, batches: tuple[int, ...], repeat: int) -> list[dict]:
    """The floor, ``ClosedLoop.step`` and the vector env on the realistic plant."""
    suffix = f" ({FIELD_SCENARIO})"
    floor_ticks = max(10, ticks // 10)
    # one gimbal and the vector environment's batch of the target (256)
    sizes = (batches[0], max(b for b in batches if b <= 256))
    rows = []
    for batch in sizes:
        physics = scenario_physics(batch, floor_ticks, FIELD_SCENARIO)
        rows.append(
            _row(f"mj_step loop{suffix}", batch, bare_mj_step(physics, floor_ticks, repeat))
        )
        if batch > 1:
            floor = rollout_floor(physics, floor_ticks, repeat)
            rows.append(_row(f"mujoco.rollout 2 threads{suffix}", batch, floor))
    loop = load_scenario(FIELD_SCENARIO).build()
    loop.reset(1, np.random.default_rng(0))
    rows.append(_row(f"ClosedLoop.step{suffix}", 1, loop_step(loop, ticks, repeat)))
    for batch in sizes:
        vector = gymnasium.make_vec(
            FIELD_ENV_ID, num_envs=batch, vectorization_mode="vector_entry_point"
        )
        n = max(10, ticks // batch)
        rows.append(_row(f"GimbalVectorEnv{suffix}", batch, env_step(vector, n, repeat)))
        vector.close()
    return rows


def env_rows(quick: bool, repeat: int) -> tuple[list[dict], dict]:
    """The table's rows and the summary ratios and memory figures."""
    ticks = 50 if quick else 2000
    batches = (1, 4) if quick else (1, 16, 256, 1024)
    sync_batches = (4,) if quick else (16, 256)
    short = 100 if quick else 5000
    # the longest a filter runs here: the memory episode, or a row's warm-up and blocks
    schedule_ages = max(10 * short, 5 * ticks * (repeat + 1))
    schedule_seconds = build_gain_schedule(schedule_ages)
    rows = [
        _row("mj_step loop", 1, bare_mj_step(scenario_physics(1, 5 * ticks), 5 * ticks, repeat))
    ]
    floor_ticks = max(10, ticks // 10)
    for batch in batches[1:]:
        physics = scenario_physics(batch, floor_ticks)
        rows.append(_row("mj_step loop", batch, bare_mj_step(physics, floor_ticks, repeat)))
        rows.append(
            _row("mujoco.rollout 2 threads", batch, rollout_floor(physics, floor_ticks, repeat))
        )
    empty = empty_env()
    rows.append(_row("Gymnasium wrappers, empty env", 1, env_step(empty, 5 * ticks, repeat)))
    empty.close()
    for fused in (False, True):
        suffix = ", fused" if fused else ""
        scenario = load_scenario(DEFAULT_SCENARIO)
        loop = dataclasses.replace(scenario, fused=fused).build()
        loop.reset(1, np.random.default_rng(0))
        rows.append(_row(f"ClosedLoop.step{suffix}", 1, loop_step(loop, ticks, repeat)))
        # the fused tick takes the shipped Kalman filter only
        for name in ("kalman",) if quick or fused else FILTERS:
            env = env_for(name, fused)
            rows.append(_row(f"env.step ({name}){suffix}", 1, env_step(env, ticks, repeat)))
            env.close()
        for batch in batches:
            vector = gymnasium.make_vec(
                ENV_ID, num_envs=batch, vectorization_mode="vector_entry_point", fused=fused
            )
            n = max(10, ticks // batch)
            rows.append(_row(f"GimbalVectorEnv{suffix}", batch, env_step(vector, n, repeat)))
            vector.close()
    rows.extend(field_rows(ticks, batches, repeat))
    for batch in sync_batches:
        sync = gymnasium.make_vec(ENV_ID, num_envs=batch, vectorization_mode="sync")
        rows.append(_row("SyncVectorEnv", batch, env_step(sync, max(5, ticks // batch), repeat)))
        sync.close()
    pendulum = gymnasium.make("InvertedPendulum-v5")
    rows.append(_row("InvertedPendulum-v5 env.step", 1, env_step(pendulum, ticks, repeat)))
    steps = pendulum.unwrapped.frame_skip
    rows.append(
        _row(
            "InvertedPendulum-v5 mj_step loop",
            1,
            steps * bare_mj_step(resting_physics(pendulum, steps * ticks), steps * ticks, repeat),
        )
    )
    pendulum.close()

    def us(name: str, batch: int = 1) -> float:
        return next(
            r["us_per_gimbal_tick"] for r in rows if r["row"] == name and r["batch"] == batch
        )

    vector = gymnasium.make_vec(
        ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", max_episode_steps=100 * short
    )
    memory = {
        "steps_short": short,
        "peak_bytes_short": peak_memory(vector, short),
        "steps_long": 10 * short,
        "peak_bytes_long": peak_memory(vector, 10 * short),
    }
    vector.close()
    memory["long_over_short"] = memory["peak_bytes_long"] / memory["peak_bytes_short"]

    def loop_ratios(suffix: str) -> dict:
        """The loop's and the environments' ratios to their floors, for one path."""
        prefix = "fused_" if suffix else ""
        return {
            f"{prefix}env_step_over_mj_step": us(f"env.step (kalman){suffix}")
            / us("mj_step loop"),
            f"{prefix}closed_loop_step_over_mj_step": us(f"ClosedLoop.step{suffix}")
            / us("mj_step loop"),
            **{
                f"{prefix}vector_env_{n}_over_rollout_{n}": us(f"GimbalVectorEnv{suffix}", n)
                / us("mujoco.rollout 2 threads", n)
                for n in batches[1:]
            },
            f"{prefix}real_time_factor_env_step": 1e3 / us(f"env.step (kalman){suffix}"),
        }

    summary = {
        **loop_ratios(""),
        "inverted_pendulum_env_over_mj_step": us("InvertedPendulum-v5 env.step")
        / us("InvertedPendulum-v5 mj_step loop"),
        **{
            f"sync_{n}_over_vector_env_{n}": us("SyncVectorEnv", n) / us("GimbalVectorEnv", n)
            for n in sync_batches
        },
        # the physics alone on one thread, against the two-thread floor
        **{
            f"mj_step_loop_{n}_over_rollout_{n}": us("mj_step loop", n)
            / us("mujoco.rollout 2 threads", n)
            for n in batches[1:]
        },
        "gymnasium_wrappers_over_mj_step": us("Gymnasium wrappers, empty env")
        / us("mj_step loop"),
        **{
            f"field_vector_env_{n}_over_rollout_{n}": us(f"GimbalVectorEnv ({FIELD_SCENARIO})", n)
            / us(f"mujoco.rollout 2 threads ({FIELD_SCENARIO})", n)
            for n in [max(b for b in batches if b <= 256)]
        },
        "calls_per_env_step": calls_per_step(env_for("kalman"), 20 if quick else 200),
        "memory": memory,
        "gain_schedule": {"ages_built_ahead": schedule_ages, "us_per_age": 1e6 * schedule_seconds},
    }
    summary.update(loop_ratios(", fused"), fused_start=fused_start())
    return rows, summary


def env_text(rows: list[dict], summary: dict) -> str:
    """The environment rows and ratios as a printed table."""
    columns = [
        ("row", "row", "34s"),
        ("batch", "batch", "5d"),
        ("us_per_tick", "µs/tick", "10.2f"),
        ("us_per_gimbal_tick", "µs/gimbal/tick", "15.3f"),
    ]
    ratios = {
        key: value
        for key, value in summary.items()
        if key not in ("memory", "fused_start", "gain_schedule")
    }
    lines = text_table(columns, rows, ratios)
    memory = summary["memory"]
    lines.append(
        f"{'peak memory, long over short episode':45s} {memory['long_over_short']:.2f} "
        f"({memory['peak_bytes_short'] / 1e6:.1f} MB over {memory['steps_short']} steps, "
        f"{memory['peak_bytes_long'] / 1e6:.1f} MB over {memory['steps_long']})"
    )
    schedule = summary["gain_schedule"]
    lines.append(
        f"{'Kalman gain schedule, built ahead (untimed)':45s} {schedule['ages_built_ahead']} "
        f"ages, {schedule['us_per_age']:.1f} µs per age once per process"
    )
    if "fused_start" in summary:
        start = summary["fused_start"]
        lines.append(
            f"{'first fused tick, empty / warm numba cache':45s} "
            f"{start['first_tick_empty_cache_s']:.2f} s / {start['first_tick_warm_cache_s']:.2f} s"
        )
    return "\n".join(lines)
