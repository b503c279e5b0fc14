"""The environment rows of ``gimbal-sim bench``: what a step costs against the physics floor.

In one process, one after the other (read the ratios; the machine is shared):

=============================  ===================================================
row                            what is timed, per control tick
=============================  ===================================================
``mj_step loop``               a bare Python loop of ``mujoco.mj_step`` on the
                               shipped model: the floor at one gimbal
``mujoco.rollout``             ``mujoco.rollout.Rollout`` (2 threads) stepping N
                               data of the model, per gimbal-tick: the floor at N
``ClosedLoop.step``            the default scenario's loop (sensors, Kalman, PI)
``env.step``                   ``gymnasium.make("gimbal_sim/Sway-v0")`` with its
                               default wrappers, per filter
``GimbalVectorEnv``            the native vector env at N gimbals, per gimbal-tick
``SyncVectorEnv``              N single environments, per gimbal-tick
``InvertedPendulum-v5``        Gymnasium's own, and its bare ``mj_step`` loop
=============================  ===================================================

and the peak memory (tracemalloc) of an unrecorded episode of the vector env
over a short and a ten-times longer duration: flat means no per-tick growth.
"""

from __future__ import annotations

import gc
import time
import tracemalloc
from collections.abc import Callable

import gymnasium
import mujoco
import numpy as np

from gimbal_sim.filters import FILTERS
from gimbal_sim.resources import model_path
from gimbal_sim.scenario import DEFAULT_SCENARIO, load_scenario

ENV_ID = "gimbal_sim/Sway-v0"


def _per_tick(run: Callable[[int], None], ticks: int, repeat: int) -> float:
    """Median seconds per tick over ``repeat`` blocks of ``ticks`` (after a warm-up)."""
    run(max(1, ticks // 10))
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run(ticks)
        times.append((time.perf_counter() - start) / ticks)
    return float(np.median(times))


def _row(name: str, batch: int, seconds: float) -> dict:
    return {
        "row": name,
        "batch": batch,
        "us_per_tick": 1e6 * seconds,
        "us_per_gimbal_tick": 1e6 * seconds / batch,
    }


def bare_mj_step(model: mujoco.MjModel, ticks: int, repeat: int) -> float:
    data = mujoco.MjData(model)

    def run(n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(model, data)

    return _per_tick(run, ticks, repeat)


def rollout_floor(model: mujoco.MjModel, batch: int, ticks: int, repeat: int) -> float:
    """Seconds per tick for ``batch`` data stepped one tick per call by a persistent Rollout."""
    from mujoco import rollout

    threads = 2
    datas = [mujoco.MjData(model) for _ in range(threads)]  # one per thread
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    start = np.zeros(size)
    mujoco.mj_getState(model, datas[0], start, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.tile(start, (batch, 1))
    models = [model] * batch
    with rollout.Rollout(nthread=threads) as runner:

        def run(n: int) -> None:
            nonlocal state
            for _ in range(n):
                state = runner.rollout(models, datas, state, nstep=1)[0][:, -1]

        return _per_tick(run, ticks, repeat)


def env_step(env, ticks: int, repeat: int) -> float:
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)

    def run(n: int) -> None:
        for _ in range(n):
            env.step(action)

    return _per_tick(run, ticks, repeat)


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


def env_rows(quick: bool, repeat: int) -> tuple[list[dict], dict]:
    """The table's rows and the summary ratios and memory figures."""
    ticks = 50 if quick else 2000
    batches = (1, 4) if quick else (1, 16, 256, 1024)
    sync_batch = 4 if quick else 256
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    rows = [_row("mj_step loop", 1, bare_mj_step(model, 5 * ticks, repeat))]
    floor_batch = batches[-1] if quick else 256
    rows.append(
        _row(
            "mujoco.rollout 2 threads",
            floor_batch,
            rollout_floor(model, floor_batch, max(10, ticks // 10), repeat),
        )
    )
    loop = load_scenario(DEFAULT_SCENARIO).build()
    loop.reset(1, np.random.default_rng(0))
    rows.append(
        _row(
            "ClosedLoop.step",
            1,
            _per_tick(lambda n: [loop.step() for _ in range(n)], ticks, repeat),
        )
    )
    for name in FILTERS if not quick else ("kalman",):
        scenario = load_scenario(DEFAULT_SCENARIO)
        if scenario.stage_names()["filter"] != name:
            scenario = scenario.with_stages(filter=name)
        env = gymnasium.make(ENV_ID, scenario=scenario)
        rows.append(_row(f"env.step ({name})", 1, env_step(env, ticks, repeat)))
        env.close()
    for batch in batches:
        vector = gymnasium.make_vec(
            ENV_ID, num_envs=batch, vectorization_mode="vector_entry_point"
        )
        n = max(10, ticks // batch)
        rows.append(_row("GimbalVectorEnv", batch, env_step(vector, n, repeat)))
        vector.close()
    sync = gymnasium.make_vec(ENV_ID, num_envs=sync_batch, vectorization_mode="sync")
    rows.append(
        _row("SyncVectorEnv", sync_batch, env_step(sync, max(5, ticks // sync_batch), repeat))
    )
    sync.close()
    pendulum = gymnasium.make("InvertedPendulum-v5")
    rows.append(_row("InvertedPendulum-v5 env.step", 1, env_step(pendulum, ticks, repeat)))
    pendulum_model = pendulum.unwrapped.model
    steps = pendulum.unwrapped.frame_skip
    rows.append(
        _row(
            "InvertedPendulum-v5 mj_step loop",
            1,
            steps * bare_mj_step(pendulum_model, steps * ticks, repeat),
        )
    )
    pendulum.close()

    def us(name: str, batch: int = 1) -> float:
        return next(
            r["us_per_gimbal_tick"] for r in rows if r["row"] == name and r["batch"] == batch
        )

    short = 100 if quick else 5000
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
    big = batches[-1] if 256 not in batches else 256
    summary = {
        "env_step_over_mj_step": us("env.step (kalman)") / us("mj_step loop"),
        "inverted_pendulum_env_over_mj_step": us("InvertedPendulum-v5 env.step")
        / us("InvertedPendulum-v5 mj_step loop"),
        f"vector_env_{big}_over_rollout_{floor_batch}": us("GimbalVectorEnv", big)
        / us("mujoco.rollout 2 threads", floor_batch),
        f"sync_{sync_batch}_over_vector_env_{sync_batch}": us("SyncVectorEnv", sync_batch)
        / us("GimbalVectorEnv", sync_batch)
        if sync_batch in batches
        else None,
        "closed_loop_step_over_mj_step": us("ClosedLoop.step") / us("mj_step loop"),
        "real_time_factor_env_step": 1e3 / us("env.step (kalman)"),
        "memory": memory,
    }
    return rows, summary


def env_text(rows: list[dict], summary: dict) -> str:
    """The environment rows and ratios as a printed table."""
    lines = [f"{'row':34s} {'batch':>5s} {'µs/tick':>10s} {'µs/gimbal/tick':>15s}"]
    for r in rows:
        lines.append(
            f"{r['row']:34s} {r['batch']:5d} {r['us_per_tick']:10.2f} "
            f"{r['us_per_gimbal_tick']:15.3f}"
        )
    lines.append("")
    for key, value in summary.items():
        if key != "memory" and value is not None:
            lines.append(f"{key:45s} {value:.2f}")
    memory = summary["memory"]
    lines.append(
        f"{'peak memory, long over short episode':45s} {memory['long_over_short']:.2f} "
        f"({memory['peak_bytes_short'] / 1e6:.1f} MB over {memory['steps_short']} steps, "
        f"{memory['peak_bytes_long'] / 1e6:.1f} MB over {memory['steps_long']})"
    )
    return "\n".join(lines)
