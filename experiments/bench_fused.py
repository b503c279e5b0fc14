"""Issue 12: the fused tick (gimbal_sim.fused) against the general ClosedLoop.step.

Usage: ``python experiments/bench_fused.py [--out results.json]``

Rows, all timed in this one process (median of blocks, after a warm-up;
ratios are what to read on a shared machine):

================================  ==========================================
``mj_step loop``                  a bare loop of ``mj_step`` replaying the
                                  default scenario's physics (the floor)
``ClosedLoop.step`` (B)           the general path, ``envs/sway.toml``
``FusedTick.step`` (B)            the fused path on the same scenario
``fused part: ...``               the pieces of one fused tick at B = 1
``env.step``                      ``gimbal_sim/Sway-v0``, as shipped and with
                                  ``FusedTick.step`` in place of its loop's
================================  ==========================================

The Kalman gain schedule (shared by both loops, ~20 µs per age until it
freezes) is built ahead, out of the timing: it is paid once per model and
process. Cold start: the first fused tick in a fresh process, with an empty
numba cache (compilation) and with the cache it left (loading), measured in
child processes so that each starts cold.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import types
from collections.abc import Callable

import numpy as np

from gimbal_sim.commands.bench_env import bare_mj_step, scenario_physics
from gimbal_sim.commands.bench_timing import timed
from gimbal_sim.fused import FusedTick
from gimbal_sim.scenario import load_scenario

SCENARIO = "envs/sway.toml"

_COLD_START = """
import json, time
t0 = time.perf_counter()
import numpy as np
from gimbal_sim.scenario import load_scenario
from gimbal_sim.fused import FusedTick
loop = load_scenario({scenario!r}).build()
loop.reset(1, np.random.default_rng(0))
loop.step()  # the tick after a reset runs on the general path (sensor start-up)
t1 = time.perf_counter()
fused = FusedTick(loop)  # imports numba and the kernel module
t2 = time.perf_counter()
fused.step()  # compiles the kernels, or loads them from the cache
t3 = time.perf_counter()
print(json.dumps({{"import_numba_and_kernels_s": t2 - t1, "first_fused_step_s": t3 - t2,
                  "process_to_first_fused_tick_s": t3 - t0}}))
"""


def cold_start() -> dict:
    """First fused tick in a child process: empty numba cache, then the cache it left."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = {}
        for name in ("empty_cache", "warm_cache"):
            child = subprocess.run(
                [sys.executable, "-c", _COLD_START.format(scenario=SCENARIO)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            out[name] = json.loads(child.stdout.strip().splitlines()[-1])
    return out


def _loops(batch: int):
    """A general and a fused loop of the scenario, reset alike and past their start-up."""
    scenario = load_scenario(SCENARIO)
    general, loop = scenario.build(), scenario.build()
    fused = FusedTick(loop)
    for each in (general, loop):
        each.reset(batch, np.random.default_rng(0))
    general.filter.schedule.ensure(40_000)  # shared by both: built ahead, untimed
    return general, fused


def _per_tick(step: Callable[[], object], ticks: int, repeat: int) -> float:
    return timed(lambda n: [step() for _ in range(n)], ticks, repeat, warm_up=max(1, ticks // 5))


def fused_parts(fused: FusedTick, ticks: int, repeat: int) -> dict[str, float]:
    """Seconds of the pieces of one fused tick at batch 1 (their sum is less than the
    tick: the wrapper's own Python, the per-tick output arrays and the checks)."""
    loop = fused.loop
    captured: dict[str, tuple] = {}
    kernels = fused._k
    spy = types.SimpleNamespace(**vars(kernels))
    for name in ("before_physics", "after_physics"):
        kernel = getattr(kernels, name)
        setattr(spy, name, lambda *a, _k=kernel, _n=name: captured.setdefault(_n, a) and _k(*a))
    fused._k = spy
    while "after_physics" not in captured:
        fused.step()
    fused._k = kernels
    after = list(captured["after_physics"])
    after[3] = after[4] + loop.plant.timestep  # a clock that advanced: no hand-over
    rows, accelerations, time, angular, los = after[6], after[7], after[4], after[8], after[9]
    tick = fused.step()

    def assemble() -> None:
        truth = loop.plant._assemble_truth(rows, accelerations, time, angular, los)
        type(tick)(truth, tick.measurement, tick.estimate, tick.command, tick.torque_command)
        type(tick.measurement)(
            time=time.copy(),
            gyro=tick.measurement.gyro,
            accel_pairs=tick.measurement.accel_pairs,
            encoder=tick.measurement.encoder,
        )
        type(tick.estimate)(
            rejected=tick.estimate.rejected,
            **{n: after[-4][:, c] for n, c in fused._estimate_fields(loop.filter)},
        )

    parts = {
        "plant._step_gimbals (mj_step + ctrl copy)": loop.plant._step_gimbals,
        "before_physics kernel call": lambda: kernels.before_physics(*captured["before_physics"]),
        "after_physics kernel call": lambda: kernels.after_physics(*after),
        "Tick assembly (PlantTruth views, Measurement, Estimate, Tick)": assemble,
    }
    return {name: _per_tick(run, ticks, repeat) for name, run in parts.items()}


def env_steps(ticks: int, repeat: int) -> dict[str, float]:
    """Seconds per ``env.step`` of ``gimbal_sim/Sway-v0`` (default wrappers, zero action),
    as shipped and with the fused tick standing in for its loop's step."""
    import gymnasium

    out = {}
    for name, fused in (("env.step", False), ("env.step, FusedTick.step in place", True)):
        env = gymnasium.make("gimbal_sim/Sway-v0")
        env.reset(seed=0)
        loop = env.unwrapped._task.loop
        if fused:
            loop.step = FusedTick(loop).step
        loop.filter.schedule.ensure(40_000)
        action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)

        def run(n: int, env=env, action=action) -> None:
            for _ in range(n):
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()

        out[name] = timed(run, ticks, repeat, warm_up=ticks // 5)
        env.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="JSON file for the results")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rows = []

    def row(name: str, batch: int, seconds: float) -> None:
        rows.append({"row": name, "batch": batch, "us_per_tick": 1e6 * seconds})
        print(f"{name:62s} B={batch:4d} {1e6 * seconds:10.2f} µs/tick", file=sys.stderr)

    ticks = 2000
    row("mj_step loop", 1, bare_mj_step(scenario_physics(1, ticks), ticks, args.repeat))
    general, fused = _loops(1)
    row("ClosedLoop.step", 1, _per_tick(general.step, ticks // 4, args.repeat))
    row("FusedTick.step", 1, _per_tick(fused.step, ticks, args.repeat))
    for name, seconds in fused_parts(fused, ticks, args.repeat).items():
        row(f"fused part: {name}", 1, seconds)
    for name, seconds in env_steps(ticks // 2, args.repeat).items():
        row(name, 1, seconds)
    general, fused = _loops(256)
    row("ClosedLoop.step", 256, _per_tick(general.step, 40, args.repeat))
    row("FusedTick.step", 256, _per_tick(fused.step, 40, args.repeat))
    floor = rows[0]["us_per_tick"]
    for r in rows:
        r["us_per_gimbal_tick"] = r["us_per_tick"] / r["batch"]
        r["over_mj_step"] = r["us_per_gimbal_tick"] / floor
    results = {"rows": rows, "cold_start": cold_start()}
    print(json.dumps(results, indent=2))
    if args.out:
        with open(args.out, "w") as out:
            json.dump(results, out, indent=2)


if __name__ == "__main__":
    main()
