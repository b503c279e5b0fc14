"""What a compiled tick inside ``mj_step`` costs: MuJoCo's control callback as the fast path.

Run ``python benchmarks/callback_probe.py [--quick]`` (one process, rows one after the
other; the machine may be shared, so read the ratios of one run). The physics is the
default scenario's (``sway``): its loop is run for a while, the states of the batch are
taken, and every row restarts from them with the motors' and the carrier servos' last
controls, so each step does the constraint work of a moving gimbal.

Rows at one gimbal, µs per physics step:

- ``mj_step`` from Python, one call per step, and ``nstep=1000`` per call (the C cost);
- with an empty numba ``cfunc`` as ``mjcb_control``; with the dispatcher of
  :mod:`gimbal_sim.fused.callback` and no gimbal registered (its table look-up);
- with the dispatcher and a representative tick registered: sensordata read, a 4-state
  Kalman-like update (4×4 matrix products, a 2×2 inverse), a PI law per axis with
  clipping, ``ctrl`` written; written as scalar loops and as NumPy array expressions
  (which allocate inside the callback); and that tick per Python call with the
  completion of its sample (what an ``env.step`` at one gimbal would pay).

Rows at 256 gimbals, µs per gimbal-step: a Python loop of ``mj_step``; two Python
threads each looping over half (``mj_step`` releases the GIL); ``mujoco.rollout`` on two
threads, one step per call (the rollout floor of ``gimbal-sim bench``); two threads each
calling ``mj_step(m, d, nstep=k)`` per gimbal; the same with the callback tick; and a
two-thread pool stepping one tick per call, as a vector environment would.

Each row gives the wall clock's minimum and median over interleaved blocks and the
process's CPU time (all threads), with ratios to the first row (one gimbal) or to the
rollout floor (256): on a busy machine the CPU time is the steadier figure of the work,
the wall clock at two threads only shows a speed-up when two cores are free.

Then the compile time of a program (:class:`~gimbal_sim.fused.callback.GimbalProgram`)
in a fresh process with numba's cache empty and warm.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from numba import cfunc, njit, types

from gimbal_sim.fused.callback import CONTROL_CALLBACK, Batch, GimbalProgram
from gimbal_sim.scenario import load_scenario

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
THREADS = 2

# the representative tick's constants: a constant-velocity model of each axis's rate
# (x = [ω_az, ω̇_az, ω_el, ω̇_el]), the gyro's two rate columns as measurement
_T = 1e-3
A = np.array([[1, _T, 0, 0], [0, 1, 0, 0], [0, 0, 1, _T], [0, 0, 0, 1]], dtype=float)
Q = np.diag([1e-8, 1e-4, 1e-8, 1e-4])
C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
R = np.diag([1e-6, 1e-6])
GYRO = np.array([2, 1])  # imu_gyro z, y: the shipped model's first sensor
GAIN_P, GAIN_I, LIMIT = 0.5, 20.0, 0.3


@njit
def scalar_tick(sample, time, tick_end, state, torque):
    """state = [x (4), P (16, row-major), integral (2), scratch (32)]: explicit loops."""
    if not tick_end:
        return
    x, p, first, second = state[:4], state[4:20], state[22:38], state[38:54]
    # predict: x ← A x, P ← A P Aᵀ + Q
    for i in range(4):
        total = 0.0
        for k in range(4):
            total += A[i, k] * x[k]
        first[i] = total
    x[:] = first[:4]
    for i in range(4):
        for j in range(4):
            total = 0.0
            for k in range(4):
                total += A[i, k] * p[4 * k + j]
            first[4 * i + j] = total
    for i in range(4):
        for j in range(4):
            total = Q[i, j]
            for k in range(4):
                total += first[4 * i + k] * A[j, k]
            p[4 * i + j] = total
    # update with z = the two gyro rates: S = C P Cᵀ + R (2×2), K = P Cᵀ S⁻¹ (4×2)
    s00, s01 = p[0] + R[0, 0], p[2]
    s10, s11 = p[8], p[10] + R[1, 1]
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    r0 = sample[GYRO[0]] - x[0]
    r1 = sample[GYRO[1]] - x[2]
    for i in range(4):
        k0 = p[4 * i] * i00 + p[4 * i + 2] * i10
        k1 = p[4 * i] * i01 + p[4 * i + 2] * i11
        x[i] += k0 * r0 + k1 * r1
        # (I − K C) row i, for P ← (I − K C) P
        for j in range(4):
            first[4 * i + j] = (1.0 if i == j else 0.0) - k0 * C[0, j] - k1 * C[1, j]
    for i in range(4):
        for j in range(4):
            total = 0.0
            for k in range(4):
                total += first[4 * i + k] * p[4 * k + j]
            second[4 * i + j] = total
    p[:] = second[:16]
    for axis in range(2):
        error = -x[2 * axis]
        state[20 + axis] += GAIN_I * _T * error
        torque[axis] = min(max(GAIN_P * error + state[20 + axis], -LIMIT), LIMIT)


@njit
def array_tick(sample, time, tick_end, state, torque):
    """The same as :func:`scalar_tick` in NumPy array expressions (each allocates)."""
    if not tick_end:
        return
    x = state[:4]
    p = state[4:20].reshape(4, 4)
    x[:] = A @ x
    p[:] = A @ p @ A.T + Q
    s = C @ p @ C.T + R
    gain = p @ C.T @ np.linalg.inv(s)
    z = np.array([sample[GYRO[0]], sample[GYRO[1]]])
    x[:] = x + gain @ (z - C @ x)
    p[:] = (np.eye(4) - gain @ C) @ p
    error = -np.array([x[0], x[2]])
    state[20:22] += GAIN_I * _T * error
    torque[:] = np.clip(GAIN_P * error + state[20:22], -LIMIT, LIMIT)


_CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


@cfunc(types.void(types.voidptr, types.voidptr))
def empty_callback(model, data):
    """A control callback that does nothing."""


Row = tuple[str, Callable[[], tuple[Callable[[int], None], Callable[[], None]]]]
"""A row's name and its set-up: it returns ``run(n)`` (n physics steps) and a clean-up."""


def interleaved(rows: list[Row], calls: int, rounds: int) -> list[tuple]:
    """Seconds per step of each row over ``rounds`` blocks of ``calls`` steps, the rows
    taking turns block by block (each after a short warm-up): the wall clock's minimum and
    median, and the median CPU time of the process (every thread's, MuJoCo's included).
    On a shared machine a busy spell then slows every row a little, not one row a lot;
    the CPU time hardly depends on what other processes do, the wall clock does."""
    wall: dict[str, list[float]] = {name: [] for name, _ in rows}
    cpu: dict[str, list[float]] = {name: [] for name, _ in rows}
    for _ in range(rounds):
        for name, prepare in rows:
            run, cleanup = prepare()
            run(max(1, calls // 10))
            start, start_cpu = time.perf_counter(), time.process_time()
            run(calls)
            wall[name].append((time.perf_counter() - start) / calls)
            cpu[name].append((time.process_time() - start_cpu) / calls)
            cleanup()
    return [
        (name, min(wall[name]), statistics.median(wall[name]), statistics.median(cpu[name]))
        for name, _ in rows
    ]


def _nothing() -> None:
    """No clean-up."""


def moving_physics(batch: int, warm_ticks: int = 200):
    """The default scenario's model and ``batch`` MjData after ``warm_ticks`` of its loop
    (states (B, nstate) and controls (B, nu) to restart from)."""
    loop = load_scenario("sway").build()
    loop.reset(batch, np.random.default_rng(0))
    for _ in range(warm_ticks):
        loop.step()
    model = loop.plant.model
    states = np.empty((batch, mujoco.mj_stateSize(model, _STATE)))
    controls = np.empty((batch, model.nu))
    for row, data in enumerate(loop.plant.data):
        mujoco.mj_getState(model, data, states[row], _STATE)
        controls[row] = data.ctrl
    motors = np.array(
        [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, m)
            for m in ("azimuth_motor", "elevation_motor")
        ]
    )
    return model, states, controls, motors


def fresh_datas(model, states, controls) -> list[mujoco.MjData]:
    datas = []
    for state, ctrl in zip(states, controls, strict=True):
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, state, _STATE)
        data.ctrl[:] = ctrl
        datas.append(data)
    return datas


def tick_state() -> np.ndarray:
    state = np.zeros(54)
    state[4:20] = np.eye(4).ravel() * 1e-3
    return state


def single_rows(physics, programs: dict) -> list[Row]:
    """The rows at one gimbal."""
    model, states, controls, motors = physics
    data = fresh_datas(model, states[:1], controls[:1])[0]

    def stepping(nstep: int, after: Callable[[], None] | None = None) -> Callable[[int], None]:
        def run(n: int) -> None:
            mujoco.mj_setState(model, data, states[0], _STATE)
            for _ in range(n // nstep):
                mujoco.mj_step(model, data, nstep=nstep)
                if after is not None:
                    after()

        return run

    def plain(nstep: int):
        return lambda: (stepping(nstep), _nothing)

    def empty():
        mujoco.set_mjcb_control(_CALLBACK_TYPE(empty_callback.address))
        return stepping(1000), lambda: mujoco.set_mjcb_control(None)

    def dispatcher():
        CONTROL_CALLBACK.install()
        return stepping(1000), CONTROL_CALLBACK.uninstall

    def ticking(program: GimbalProgram, how: str):
        def prepare():
            CONTROL_CALLBACK.install()
            entry = CONTROL_CALLBACK.register(model, data, program, tick_state(), 1, motors)
            batch = Batch([entry])

            def compiled(n: int) -> None:
                mujoco.mj_setState(model, data, states[0], _STATE)
                for _ in range(n):
                    batch.step()

            def cleanup() -> None:
                CONTROL_CALLBACK.unregister(data)
                CONTROL_CALLBACK.uninstall()

            run = {
                "nstep": stepping(1000),
                "complete": stepping(1, batch.complete),
                "compiled": compiled,
            }[how]
            return run, cleanup

        return prepare

    rows: list[Row] = [
        ("mj_step, one call a step", plain(1)),
        ("mj_step, nstep=1000", plain(1000)),
        ("empty cfunc callback, nstep=1000", empty),
        ("dispatcher, nothing registered, nstep=1000", dispatcher),
    ]
    for name, program in programs.items():
        rows += [
            (f"{name} tick, nstep=1000", ticking(program, "nstep")),
            (f"{name} tick, mj_step + Batch.complete a step", ticking(program, "complete")),
            (f"{name} tick, Batch.step a step", ticking(program, "compiled")),
        ]
    return rows


def batch_rows(physics, program: GimbalProgram, nstep: int) -> list[Row]:
    """The rows at the physics' batch (their times are per step of the whole batch)."""
    model, states, controls, motors = physics
    batch = len(states)
    datas = fresh_datas(model, states, controls)
    halves = [datas[: batch // 2], datas[batch // 2 :]]

    def restart() -> None:
        for data, state in zip(datas, states, strict=True):
            mujoco.mj_setState(model, data, state, _STATE)

    def loop(n: int) -> None:
        restart()
        for _ in range(n):
            for data in datas:
                mujoco.mj_step(model, data)

    def threaded(part_run: Callable[[int, int], None]) -> Callable[[int], None]:
        """``part_run(index, n)`` on each of the threads at once."""

        def run(n: int) -> None:
            restart()
            workers = [threading.Thread(target=part_run, args=(i, n)) for i in range(THREADS)]
            for w in workers:
                w.start()
            for w in workers:
                w.join()

        return run

    def each_step(index: int, n: int) -> None:
        for _ in range(n):
            for data in halves[index]:
                mujoco.mj_step(model, data)

    def many_steps(index: int, n: int) -> None:
        for _ in range(n // nstep):
            for data in halves[index]:
                mujoco.mj_step(model, data, nstep=nstep)

    def rollout_floor():
        """A persistent ``Rollout`` stepping the batch a step per call (the floor of
        ``gimbal-sim bench``)."""
        from mujoco import rollout

        runner = rollout.Rollout(nthread=THREADS)
        scratch = [mujoco.MjData(model) for _ in range(THREADS)]
        models, control = [model] * batch, controls[:, None, :]

        def run(n: int) -> None:
            state = states
            for _ in range(n):
                state = runner.rollout(models, scratch, state, control)[0][:, -1]

        return run, runner.close

    def ticking(how: str):
        def prepare():
            CONTROL_CALLBACK.install()
            entries = [
                CONTROL_CALLBACK.register(model, d, program, tick_state(), 1, motors)
                for d in datas
            ]
            whole = Batch(entries)
            parts = [Batch(entries[: batch // 2]), Batch(entries[batch // 2 :])]
            pool = ThreadPoolExecutor(THREADS)
            barrier = threading.Barrier(THREADS)

            def compiled(n: int) -> None:
                restart()
                for _ in range(n):
                    whole.step()

            def compiled_part(index: int, n: int) -> None:
                for _ in range(n):
                    parts[index].step()
                    barrier.wait()  # a vector environment's tick: every gimbal, then outputs

            def pooled(n: int) -> None:
                restart()
                for _ in range(n):
                    list(pool.map(Batch.step, parts))

            def cleanup() -> None:
                pool.shutdown()
                for data in datas:
                    CONTROL_CALLBACK.unregister(data)
                CONTROL_CALLBACK.uninstall()

            run = {
                "loop": loop,
                "nstep": threaded(many_steps),
                "compiled": compiled,
                "barrier": threaded(compiled_part),
                "pool": pooled,
            }[how]
            return run, cleanup

        return prepare

    return [
        ("Python loop of mj_step", lambda: (loop, _nothing)),
        (f"{THREADS} threads, mj_step per data per step", lambda: (threaded(each_step), _nothing)),
        (
            f"{THREADS} threads, mj_step(nstep={nstep}) per data",
            lambda: (threaded(many_steps), _nothing),
        ),
        (f"mujoco.rollout {THREADS} threads, a step per call", rollout_floor),
        ("tick: Python loop of mj_step", ticking("loop")),
        (f"tick: {THREADS} threads, mj_step(nstep={nstep}) per data", ticking("nstep")),
        ("tick: Batch.step, 1 thread", ticking("compiled")),
        (f"tick: Batch.step, {THREADS} threads, a barrier a step", ticking("barrier")),
        (f"tick: Batch.step, {THREADS}-thread pool, a map a step", ticking("pool")),
    ]


_COMPILE = """
import sys, time
sys.path.insert(0, {folder!r})
import callback_probe
from gimbal_sim.fused.callback import GimbalProgram
start = time.perf_counter()
GimbalProgram(callback_probe.scalar_tick, cache_dir={cache!r})
print(time.perf_counter() - start)
"""
_IMPORT = """
import time
import gimbal_sim.fused  # the package and what it imports, untimed
start = time.perf_counter()
import gimbal_sim.fused.callback
print(time.perf_counter() - start)
"""


def compile_times() -> list[tuple[str, float]]:
    """Seconds, each in a fresh process, numba's cache empty then warm: importing the
    dispatcher (its cfunc compiled or loaded) and building a program."""
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba"))
        build = _COMPILE.format(folder=os.path.dirname(os.path.abspath(__file__)), cache=cache)
        for label in ("empty", "warm"):
            for name, code in (
                ("import gimbal_sim.fused.callback", _IMPORT),
                ("GimbalProgram(scalar tick)", build),
            ):
                out = subprocess.run(
                    [sys.executable, "-c", code],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                rows.append((f"{name}, cache {label} (s)", float(out.stdout.split()[-1])))
    return rows


def _print(rows: list, title: str, batch: int, unit: str, reference: tuple) -> None:
    """A table of :func:`interleaved`'s rows per gimbal, with ratios to ``reference``'s."""
    ratio = f"÷ {unit}"
    print(f"\n{title:50s} {'wall min':>8s} {'median':>7s} {'CPU':>7s} {ratio:>7s} {'(CPU)':>7s}")
    for name, low, middle, work in rows:
        print(
            f"{name:50s} {1e6 * low / batch:8.2f} {1e6 * middle / batch:7.2f} "
            f"{1e6 * work / batch:7.2f} {low / reference[1]:7.2f} {work / reference[3]:7.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and rounds")
    parser.add_argument("--batch", type=int, default=256)
    args = parser.parse_args()
    calls, ticks, rounds = (2000, 20, 3) if args.quick else (10000, 100, 7)
    programs = {"scalar": GimbalProgram(scalar_tick), "array": GimbalProgram(array_tick)}
    single = interleaved(single_rows(moving_physics(1), programs), calls, rounds)
    _print(single, "one gimbal, µs a physics step", 1, "bare", single[0])
    many = batch_rows(moving_physics(args.batch, warm_ticks=50), programs["scalar"], ticks)
    rows = interleaved(many, ticks, rounds)
    _print(rows, f"{args.batch} gimbals, µs a gimbal-step", args.batch, "roll", rows[3])
    print()
    for name, seconds in compile_times():
        print(f"{name:56s} {seconds:7.2f}")


if __name__ == "__main__":
    main()
