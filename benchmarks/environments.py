"""The environment rows: what a step costs against the physics floors (:mod:`.floors`).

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

import gymnasium
import numpy as np
from gymnasium.envs.registration import EnvSpec

from benchmarks.floors import bare_mj_step, resting_physics, rollout_floor, scenario_physics
from benchmarks.timing import repeated, text_table, warm_timed
from gimbal_sim.filters import FILTERS
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, load_scenario

ENV_ID = "gimbal_sim/Sway-v0"
FIELD_SCENARIO = "field-sway"
FIELD_ENV_ID = "gimbal_sim/FieldSway-v0"
"""The realistic plant's rows (``… (field-sway)``)."""
ROLLOUT = "mujoco.rollout 2 threads"


def row(name: str, batch: int, seconds: float) -> dict:
    """The JSON row of an environment or floor that takes ``seconds`` per tick of ``batch``."""
    return {
        "row": name,
        "batch": batch,
        "us_per_tick": 1e6 * seconds,
        "us_per_gimbal_tick": 1e6 * seconds / batch,
    }


class _EmptyEnv(gymnasium.Env):
    """An environment of the given spaces that does nothing: what Gymnasium's default
    wrappers cost by themselves."""

    def __init__(self, observation_space: gymnasium.Space, action_space: gymnasium.Space):
        self.observation_space, self.action_space = observation_space, action_space
        self._obs = np.zeros(observation_space.shape, dtype=observation_space.dtype)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self._obs.copy(), {}

    def step(self, action):
        return self._obs.copy(), 0.0, False, False, {}


def empty_env() -> gymnasium.Env:
    """:class:`_EmptyEnv` of :data:`ENV_ID`'s own spaces through ``gymnasium.make``, with
    the wrappers every id gets."""
    env = gymnasium.make(ENV_ID)
    spaces = {"observation_space": env.observation_space, "action_space": env.action_space}
    env.close()
    spec = EnvSpec(
        "gimbal_sim_bench/Empty-v0", entry_point=_EmptyEnv, max_episode_steps=10**9, kwargs=spaces
    )
    return gymnasium.make(spec)


def calls_per_step(env: gymnasium.Env, steps: int) -> float:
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


def loop_step(loop: ClosedLoop, ticks: int, repeat: int) -> float:
    """Seconds per ``loop.step()``."""
    return warm_timed(repeated(loop.step), ticks, repeat)


def env_step(env: gymnasium.Env | gymnasium.vector.VectorEnv, ticks: int, repeat: int) -> float:
    """Seconds per ``env.step`` of a zero action, after a reset."""
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    return warm_timed(repeated(env.step, action), ticks, repeat)


def env_for(filter_name: str, fused: bool = False) -> gymnasium.Env:
    """``gymnasium.make(ENV_ID)`` with the default scenario's filter replaced by this one."""
    scenario = load_scenario(DEFAULT_SCENARIO)
    if scenario.stage_names()["filter"] != filter_name:
        scenario = scenario.with_stages(filter=filter_name)
    return gymnasium.make(ENV_ID, scenario=scenario, fused=fused)


_FIRST_TICK = """
import time
start = time.perf_counter()
import numpy as np
from dataclasses import replace
from gimbal_sim.scenario.loader import load_scenario
loop = replace(load_scenario({scenario!r}), fused=True).build()
loop.reset(1, np.random.default_rng(0))
loop.step()
print(time.perf_counter() - start)
"""


def fused_start() -> dict:
    """Seconds from a fresh process's first import to the end of the default scenario's
    first fused tick (import, build, reset, tick), with an empty kernel cache (every
    kernel the loop runs compiled: ``GIMBAL_SIM_KERNEL_CACHE`` a new folder) and then
    with the cache it left."""
    code = _FIRST_TICK.format(scenario=DEFAULT_SCENARIO)
    with tempfile.TemporaryDirectory() as cache:
        environment = {**os.environ, "GIMBAL_SIM_KERNEL_CACHE": cache, "NUMBA_CACHE_DIR": cache}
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


def peak_memory(env: gymnasium.vector.VectorEnv, steps: int) -> int:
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


def memory_figures(short: int) -> dict:
    """Peak memory of an unrecorded episode of the vector env (4 gimbals) over ``short``
    steps and over ten times as many: flat means no per-tick growth."""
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
    return memory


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


def floor_rows(
    single_ticks: int,
    ticks: int,
    batches: tuple[int, ...],
    repeat: int,
    scenario: str = DEFAULT_SCENARIO,
) -> list[dict]:
    """The ``mj_step`` loop at each batch and, above one gimbal, the rollout floor, on
    ``scenario``'s physics (rows suffixed with its name unless it is the default one),
    in blocks of ``single_ticks`` ticks at one gimbal and ``ticks`` at more."""
    suffix = "" if scenario == DEFAULT_SCENARIO else f" ({scenario})"
    rows = []
    for batch in batches:
        n = single_ticks if batch == 1 else ticks
        physics = scenario_physics(batch, n, scenario)
        rows.append(row(f"mj_step loop{suffix}", batch, bare_mj_step(physics, n, repeat)))
        if batch > 1:
            rows.append(row(f"{ROLLOUT}{suffix}", batch, rollout_floor(physics, n, repeat)))
    return rows


def vector_rows(
    env_id: str, batches: tuple[int, ...], ticks: int, repeat: int, label: str, **kwargs: object
) -> list[dict]:
    """``GimbalVectorEnv`` of ``env_id`` at each batch (``kwargs`` to ``make_vec``)."""
    rows = []
    for batch in batches:
        vector = gymnasium.make_vec(
            env_id, num_envs=batch, vectorization_mode="vector_entry_point", **kwargs
        )
        rows.append(row(label, batch, env_step(vector, max(10, ticks // batch), repeat)))
        vector.close()
    return rows


def path_rows(
    fused: bool, ticks: int, batches: tuple[int, ...], repeat: int, quick: bool
) -> list[dict]:
    """``ClosedLoop.step``, ``env.step`` (per filter) and the vector env at each batch on
    the general or the fused path (rows suffixed ``, fused``)."""
    suffix = ", fused" if fused else ""
    loop = dataclasses.replace(load_scenario(DEFAULT_SCENARIO), fused=fused).build()
    loop.reset(1, np.random.default_rng(0))
    rows = [row(f"ClosedLoop.step{suffix}", 1, loop_step(loop, ticks, repeat))]
    # the fused tick takes the shipped Kalman filter only
    for name in ("kalman",) if quick or fused else FILTERS:
        env = env_for(name, fused)
        rows.append(row(f"env.step ({name}){suffix}", 1, env_step(env, ticks, repeat)))
        env.close()
    return rows + vector_rows(
        ENV_ID, batches, ticks, repeat, f"GimbalVectorEnv{suffix}", fused=fused
    )


def field_rows(ticks: int, batches: tuple[int, ...], repeat: int) -> list[dict]:
    """The floor, ``ClosedLoop.step`` and the vector env on the realistic plant, at one
    gimbal and at :func:`field_batch`."""
    sizes = (batches[0], field_batch(batches))
    floor_ticks = max(10, ticks // 10)
    rows = floor_rows(floor_ticks, floor_ticks, sizes, repeat, FIELD_SCENARIO)
    loop = load_scenario(FIELD_SCENARIO).build()
    loop.reset(1, np.random.default_rng(0))
    rows.append(row(f"ClosedLoop.step ({FIELD_SCENARIO})", 1, loop_step(loop, ticks, repeat)))
    return rows + vector_rows(
        FIELD_ENV_ID, sizes, ticks, repeat, f"GimbalVectorEnv ({FIELD_SCENARIO})"
    )


def field_batch(batches: tuple[int, ...]) -> int:
    """The realistic plant's vector env batch: the largest up to the issue's target of 256."""
    return max(b for b in batches if b <= 256)


def wrappers_row(ticks: int, repeat: int) -> dict:
    """Gymnasium's default wrappers around an empty env of this one's spaces."""
    empty = empty_env()
    seconds = env_step(empty, ticks, repeat)
    empty.close()
    return row("Gymnasium wrappers, empty env", 1, seconds)


def reference_rows(ticks: int, sync_batches: tuple[int, ...], repeat: int) -> list[dict]:
    """``SyncVectorEnv`` of single environments, and Gymnasium's ``InvertedPendulum-v5``
    beside its bare ``mj_step`` loop."""
    rows = []
    for batch in sync_batches:
        sync = gymnasium.make_vec(ENV_ID, num_envs=batch, vectorization_mode="sync")
        rows.append(row("SyncVectorEnv", batch, env_step(sync, max(5, ticks // batch), repeat)))
        sync.close()
    pendulum = gymnasium.make("InvertedPendulum-v5")
    rows.append(row("InvertedPendulum-v5 env.step", 1, env_step(pendulum, ticks, repeat)))
    steps = pendulum.unwrapped.frame_skip * ticks
    floor = bare_mj_step(resting_physics(pendulum, steps), steps, repeat)
    rows.append(row("InvertedPendulum-v5 mj_step loop", 1, floor * pendulum.unwrapped.frame_skip))
    pendulum.close()
    return rows


def us(rows: list[dict], name: str, batch: int = 1) -> float:
    """µs per gimbal-tick of the row ``name`` at ``batch``."""
    return next(r["us_per_gimbal_tick"] for r in rows if r["row"] == name and r["batch"] == batch)


def path_ratios(rows: list[dict], batches: tuple[int, ...], suffix: str = "") -> dict:
    """The loop's and the environments' ratios to their floors, for one path (``suffix``
    ``", fused"``: the fused one, keys prefixed ``fused_``)."""
    prefix = "fused_" if suffix else ""
    step, floor = us(rows, f"env.step (kalman){suffix}"), us(rows, "mj_step loop")
    return {
        f"{prefix}env_step_over_mj_step": step / floor,
        f"{prefix}closed_loop_step_over_mj_step": us(rows, f"ClosedLoop.step{suffix}") / floor,
        **{
            f"{prefix}vector_env_{n}_over_rollout_{n}": us(rows, f"GimbalVectorEnv{suffix}", n)
            / us(rows, ROLLOUT, n)
            for n in batches[1:]
        },
        f"{prefix}real_time_factor_env_step": 1e3 / step,
    }


def reference_ratios(
    rows: list[dict], batches: tuple[int, ...], sync_batches: tuple[int, ...]
) -> dict:
    """Gymnasium's and the physics' own ratios, and the realistic plant's vector env over
    its floor."""
    field = field_batch(batches)
    return {
        "inverted_pendulum_env_over_mj_step": us(rows, "InvertedPendulum-v5 env.step")
        / us(rows, "InvertedPendulum-v5 mj_step loop"),
        **{
            f"sync_{n}_over_vector_env_{n}": us(rows, "SyncVectorEnv", n)
            / us(rows, "GimbalVectorEnv", n)
            for n in sync_batches
        },
        # the physics alone on one thread, against the two-thread floor
        **{
            f"mj_step_loop_{n}_over_rollout_{n}": us(rows, "mj_step loop", n)
            / us(rows, ROLLOUT, n)
            for n in batches[1:]
        },
        "gymnasium_wrappers_over_mj_step": us(rows, "Gymnasium wrappers, empty env")
        / us(rows, "mj_step loop"),
        f"field_vector_env_{field}_over_rollout_{field}": us(
            rows, f"GimbalVectorEnv ({FIELD_SCENARIO})", field
        )
        / us(rows, f"{ROLLOUT} ({FIELD_SCENARIO})", field),
    }


def env_rows(quick: bool, repeat: int) -> tuple[list[dict], dict]:
    """The table's rows and the summary ratios and memory figures."""
    ticks = 50 if quick else 2000
    batches = (1, 4) if quick else (1, 16, 256, 1024)
    sync_batches = (4,) if quick else (16, 256)
    short = 100 if quick else 5000
    # the longest a filter runs here: the memory episode, or a row's warm-up and blocks
    schedule_ages = max(10 * short, 5 * ticks * (repeat + 1))
    schedule_seconds = build_gain_schedule(schedule_ages)
    rows = floor_rows(5 * ticks, max(10, ticks // 10), batches, repeat)
    rows.append(wrappers_row(5 * ticks, repeat))
    for fused in (False, True):
        rows += path_rows(fused, ticks, batches, repeat, quick)
    rows += field_rows(ticks, batches, repeat)
    rows += reference_rows(ticks, sync_batches, repeat)
    memory = memory_figures(short)
    summary = {
        **path_ratios(rows, batches),
        **reference_ratios(rows, batches, sync_batches),
        "calls_per_env_step": calls_per_step(env_for("kalman"), 20 if quick else 200),
        "memory": memory,
        "gain_schedule": {"ages_built_ahead": schedule_ages, "us_per_age": 1e6 * schedule_seconds},
    }
    summary.update(path_ratios(rows, batches, ", fused"), fused_start=fused_start())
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
            f"{'start to first fused tick, empty / warm cache':45s} "
            f"{start['first_tick_empty_cache_s']:.2f} s / {start['first_tick_warm_cache_s']:.2f} s"
        )
    return "\n".join(lines)
