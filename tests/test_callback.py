"""The compiled control callback (gimbal_sim.fused.callback) against a plain Python loop.

The subject is a toy per-gimbal tick (a first-order low-pass of the gyro every physics
step, at a tick's end a PI law per axis with clipping plus a term in the accelerometer
pairs, so that both the position/velocity-stage and the acceleration-stage sensors
matter). The reference runs the same njit kernel from Python around ``mj_step`` with the
loop's timing written out plainly (gimbal_sim.loop: sample j read after ``mj_step`` j,
the new torque switched in at the next tick's last physics step); the callback must give
the same ``ctrl`` at every physics step and the same trajectory, bit for bit, at 1 and 4
physics steps a tick, whatever the ``nstep`` of the calls, with ``mj_forward`` calls and
a reset in between. Datas not registered (of the same model or another) step as without
any callback; eight datas stepped on two threads equal the same stepped one by one.
"""

from __future__ import annotations

import copy
import ctypes
import math
import threading

import mujoco
import numpy as np
import pytest
from numba import njit

from gimbal_sim.fused.callback import (
    CONTROL_CALLBACK,
    Batch,
    ControlCallback,
    GimbalProgram,
    default_cache_dir,
    program_key,
)
from gimbal_sim.plant import GimbalPlant
from gimbal_sim.validation import SpecError

MODEL = GimbalPlant().model


def _adr(name: str) -> int:
    return int(MODEL.sensor_adr[mujoco.mj_name2id(MODEL, mujoco.mjtObj.mjOBJ_SENSOR, name)])


MOTORS = np.array(
    [
        mujoco.mj_name2id(MODEL, mujoco.mjtObj.mjOBJ_ACTUATOR, m)
        for m in ("azimuth_motor", "elevation_motor")
    ]
)
# the imu gyro's z (azimuth) and y (elevation) columns; each axis's accelerometer pair
GYRO = np.array([_adr("imu_gyro") + 2, _adr("imu_gyro") + 1])
PAIRS = np.array(
    [
        [_adr(f"accel_{axis}_plus"), _adr(f"accel_{axis}_minus")]
        for axis in ("azimuth", "elevation")
    ]
)
CARRIER = np.array(
    [mujoco.mj_name2id(MODEL, mujoco.mjtObj.mjOBJ_ACTUATOR, f"carrier_{c}") for c in "xyz"]
    + [
        mujoco.mj_name2id(MODEL, mujoco.mjtObj.mjOBJ_ACTUATOR, f"carrier_{c}")
        for c in ("roll", "pitch", "yaw")
    ]
)
CONTROL_PERIOD = 1e-3
GAIN_P, GAIN_I, GAIN_A, LIMIT = 0.8, 40.0, 0.02, 0.05


@njit
def toy_tick(sample, time, tick_end, state, torque):
    """state = [filtered rate (2), integral (2)]; torque N·m when ``tick_end``."""
    for axis in range(2):
        state[axis] += 0.3 * (sample[GYRO[axis]] - state[axis])
    if tick_end:
        command = 0.2 * math.sin(7.0 * time)
        for axis in range(2):
            error = command - state[axis]
            state[2 + axis] += GAIN_I * CONTROL_PERIOD * error
            pair = sample[PAIRS[axis, 0]] - sample[PAIRS[axis, 1]]
            u = GAIN_P * error + state[2 + axis] + GAIN_A * pair
            torque[axis] = min(max(u, -LIMIT), LIMIT)


@njit
def toy_drive(time, state, ctrl):
    """The carrier servos' position references, a function of time (rad and m)."""
    for c in range(CARRIER.size):
        ctrl[CARRIER[c]] = 0.01 * math.sin(20.0 * time + c)


@pytest.fixture(scope="module")
def program() -> GimbalProgram:
    # the user-wide cache folder: the file is named by the hash of its sources, so a
    # warm cache is never stale, and the suite does not recompile it on every run
    return GimbalProgram(toy_tick, toy_drive)


@pytest.fixture
def callback():
    CONTROL_CALLBACK.install()
    yield CONTROL_CALLBACK
    for entry in list(CONTROL_CALLBACK._entries.values()):
        CONTROL_CALLBACK.unregister(entry.data)
    CONTROL_CALLBACK.uninstall()


def _start(data: mujoco.MjData, seed: int) -> None:
    """Reset to a moving start: gimbal and carrier rates, a fixed carrier servo control."""
    rng = np.random.default_rng(seed)
    mujoco.mj_resetData(MODEL, data)
    data.qvel[:] = rng.normal(0.0, 0.3, MODEL.nv)
    data.ctrl[:] = 0.0


def _action(k: int) -> np.ndarray | None:
    """An agent's torque (N·m) for tick k in place of the controller's, on some ticks."""
    return np.array([0.01 * (k % 5) - 0.02, 0.004 * k - 0.1]) if k % 4 == 1 else None


def _reference(
    data: mujoco.MjData, substeps: int, ticks: int, reset_at: int | None, actions: bool = False
):
    """The loop's timing around mj_step in Python (ClosedLoop.step(torque)): ctrl before
    every physics step, qpos and qvel after every tick."""
    _start(data, 0)
    state, torque = np.zeros(4), np.zeros(2)
    current, previous = np.zeros(2), np.zeros(2)
    ctrl, qpos, qvel = [], [], []
    for k in range(ticks):
        if k == reset_at:
            _start(data, 1)
            state[:], current[:], previous[:] = 0.0, 0.0, 0.0
        action = _action(k) if actions else None
        applied = current if action is None else action
        for i in range(substeps):
            data.ctrl[MOTORS] = applied if i == substeps - 1 else previous
            toy_drive(data.time, state, data.ctrl)
            ctrl.append(data.ctrl.copy())
            time = data.time
            mujoco.mj_step(MODEL, data)
            toy_tick(data.sensordata.copy(), time, i == substeps - 1, state, torque)
        previous, current = applied, torque.copy()
        qpos.append(data.qpos.copy())
        qvel.append(data.qvel.copy())
    return np.array(ctrl), np.array(qpos), np.array(qvel)


@pytest.mark.parametrize("actions", [False, True])
@pytest.mark.parametrize("substeps", [1, 4])
def test_step_by_step_equals_the_python_loop(callback, program, substeps, actions):
    """One mj_step per call (ctrl seen at every physics step), with mj_forward calls in
    between and a reset midway; the tick completed after each tick's last step (now and
    then twice); with an agent's torques on some ticks, given before or after such an
    mj_forward."""
    ticks, reset_at = 60, 37
    expected = _reference(mujoco.MjData(MODEL), substeps, ticks, reset_at, actions)
    data = mujoco.MjData(MODEL)
    _start(data, 0)
    state = np.zeros(4)
    entry = callback.register(MODEL, data, program, state, substeps, MOTORS)
    ctrl, qpos, qvel = [], [], []
    for k in range(ticks):
        if k == reset_at:
            _start(data, 1)
            state[:] = 0.0
            entry.reset()
        action = _action(k) if actions else None
        for i in range(substeps):
            if action is not None and i == 0 and k % 8 == 1:
                entry.apply(action)
            if (k + i) % 3 == 0:
                mujoco.mj_forward(MODEL, data)  # e.g. a render: it must change nothing
            if action is not None and i == 0 and k % 8 == 5:
                entry.apply(action)
            mujoco.mj_step(MODEL, data)
            ctrl.append(data.ctrl.copy())
        callback.complete([entry])
        if k % 5 == 0:
            callback.complete([entry])  # nothing pending: nothing done
        qpos.append(data.qpos.copy())
        qvel.append(data.qvel.copy())
    assert entry.ticks == ticks - reset_at
    assert not entry.desynchronized
    np.testing.assert_array_equal(np.array(ctrl), expected[0])
    np.testing.assert_array_equal(np.array(qpos), expected[1])
    np.testing.assert_array_equal(np.array(qvel), expected[2])


@pytest.mark.parametrize("substeps", [1, 4])
def test_nstep_calls_equal_the_python_loop(callback, program, substeps):
    """A tick per call (mj_step(nstep=n), then complete), the same through the compiled
    Batch.step, and the whole run in one call."""
    ticks = 50
    _, qpos, qvel = _reference(mujoco.MjData(MODEL), substeps, ticks, None)
    per_tick, compiled, whole = (mujoco.MjData(MODEL) for _ in range(3))
    entries = []
    for data in (per_tick, compiled, whole):
        _start(data, 0)
        entries.append(callback.register(MODEL, data, program, np.zeros(4), substeps, MOTORS))
    batch = Batch(entries[1:2])
    for k in range(ticks):
        mujoco.mj_step(MODEL, per_tick, nstep=substeps)
        callback.complete(entries[:1])
        batch.step(substeps)
        for data in (per_tick, compiled):
            np.testing.assert_array_equal(data.qpos, qpos[k])
            np.testing.assert_array_equal(data.qvel, qvel[k])
    mujoco.mj_step(MODEL, whole, nstep=ticks * substeps)
    np.testing.assert_array_equal(whole.qpos, qpos[-1])
    np.testing.assert_array_equal(whole.qvel, qvel[-1])
    assert entries[2].ticks == ticks - 1  # the last tick's sample is still pending
    callback.complete(entries[2:])
    for entry in entries[1:]:
        np.testing.assert_array_equal(entry.torque, entries[0].torque)


def test_unregistered_datas_step_as_without_a_callback(callback, program):
    """Another data of the same model and a data of another model: untouched."""
    pendulum = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="hinge" axis="0 1 0"/>'
        '<geom size=".1" pos="0 0 -.5"/>'
        '</body></worldbody><actuator><motor joint="hinge"/></actuator></mujoco>'
    )
    gimbal = mujoco.MjData(MODEL)
    callback.register(MODEL, gimbal, program, np.zeros(4), 1, MOTORS)
    runs = {}
    for installed in (True, False):
        if not installed:
            callback.uninstall()
        same, other = mujoco.MjData(MODEL), mujoco.MjData(pendulum)
        _start(same, 2)
        same.ctrl[MOTORS] = [0.01, -0.02]
        other.qpos[0], other.ctrl[0] = 0.4, 0.1
        for _ in range(30):
            mujoco.mj_step(MODEL, gimbal)
            mujoco.mj_step(MODEL, same)
            mujoco.mj_step(pendulum, other)
        runs[installed] = (same.qpos.copy(), same.ctrl.copy(), other.qpos.copy())
    for with_callback, without in zip(runs[True], runs[False], strict=True):
        np.testing.assert_array_equal(with_callback, without)


def test_threads_equal_sequential(callback, program):
    """Eight gimbals (different starts) on two threads, each mj_step(nstep=…) over its
    half of the batch and completing it, or Batch.step of its half: equal to stepping
    them one after another."""
    substeps, ticks = 4, 40
    finals = []
    for mode in ("sequential", "threads", "compiled threads"):
        datas = [mujoco.MjData(MODEL) for _ in range(8)]
        entries = []
        for i, data in enumerate(datas):
            _start(data, 10 + i)
            entries.append(callback.register(MODEL, data, program, np.zeros(4), substeps, MOTORS))

        def run(part: slice, datas=datas, entries=entries, mode=mode) -> None:
            batch = Batch(entries[part])
            for _ in range(ticks):
                if mode == "compiled threads":
                    batch.step(substeps)
                    continue
                for data in datas[part]:
                    mujoco.mj_step(MODEL, data, nstep=substeps)
                batch.complete()

        if mode != "sequential":
            workers = [threading.Thread(target=run, args=(s,)) for s in (slice(0, 4), slice(4, 8))]
            for w in workers:
                w.start()
            for w in workers:
                w.join()
        else:
            run(slice(0, 8))
        finals.append(
            np.array(
                [
                    np.concatenate([d.qpos, d.qvel, e.torque])
                    for d, e in zip(datas, entries, strict=True)
                ]
            )
        )
        for data in datas:
            callback.unregister(data)
    np.testing.assert_array_equal(finals[1], finals[0])
    np.testing.assert_array_equal(finals[2], finals[0])
    assert np.ptp(finals[0][:, -2:], axis=0).min() > 0  # the gimbals did differ


def test_registering_while_another_thread_steps(callback, program):
    """Tables swapped in while a thread is inside mj_step: its gimbal runs as alone."""
    substeps, ticks = 4, 300
    finals = []
    for churn in (False, True):
        data = mujoco.MjData(MODEL)
        _start(data, 3)
        entry = callback.register(MODEL, data, program, np.zeros(4), substeps, MOTORS)
        batch = Batch([entry])

        def run(batch=batch) -> None:
            for _ in range(ticks):
                batch.step(substeps)

        worker = threading.Thread(target=run)
        others = [mujoco.MjData(MODEL) for _ in range(5)]
        worker.start()
        while churn and worker.is_alive():
            for other in others:
                callback.register(MODEL, other, program, np.zeros(4), 1, MOTORS)
            for other in others:
                callback.unregister(other)
        worker.join()
        finals.append(np.concatenate([data.qpos, data.qvel, entry.torque]))
        callback.unregister(data)
    np.testing.assert_array_equal(finals[1], finals[0])


def test_previous_compiled_callback_chained_and_restored(program):
    """A compiled callback installed before gets the datas not registered, and is back
    after uninstall."""
    seen = []
    previous = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(
        lambda m, d: seen.append(d)
    )
    mujoco.set_mjcb_control(previous)
    try:
        CONTROL_CALLBACK.install()
        gimbal, other = mujoco.MjData(MODEL), mujoco.MjData(MODEL)
        CONTROL_CALLBACK.register(MODEL, gimbal, program, np.zeros(4), 1, MOTORS)
        mujoco.mj_step(MODEL, gimbal)
        mujoco.mj_step(MODEL, other)
        assert seen == [other._address]
        CONTROL_CALLBACK.unregister(gimbal)
        CONTROL_CALLBACK.uninstall()
        assert mujoco.get_mjcb_control() is previous
    finally:
        CONTROL_CALLBACK.uninstall()
        mujoco.set_mjcb_control(None)


def test_a_reset_behind_the_registry_is_flagged(callback, program):
    data = mujoco.MjData(MODEL)
    entry = callback.register(MODEL, data, program, np.zeros(4), 1, MOTORS)
    mujoco.mj_step(MODEL, data, nstep=5)
    mujoco.mj_resetData(MODEL, data)
    mujoco.mj_step(MODEL, data)
    assert entry.desynchronized
    entry.reset()
    assert not entry.desynchronized


def test_bad_registrations_are_refused(callback, program):
    data = mujoco.MjData(MODEL)
    for kwargs, words in (
        ({"substeps": 0}, "substeps = 0"),
        ({"motor_columns": [0, 0]}, "motor_columns = [0, 0]"),
        ({"motor_columns": [MODEL.nu]}, f"[0, {MODEL.nu})"),
        ({"state": np.zeros(4, np.float32)}, "float64"),
    ):
        arguments = {"state": np.zeros(4), "substeps": 1, "motor_columns": MOTORS} | kwargs
        with pytest.raises(SpecError, match=words.replace("[", r"\[").replace(")", r"\)")):
            callback.register(MODEL, data, program, **arguments)
    rk4 = copy.copy(MODEL)
    rk4.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    with pytest.raises(SpecError, match="RK4"):
        callback.register(rk4, mujoco.MjData(rk4), program, np.zeros(4), 1, MOTORS)
    entry = callback.register(MODEL, data, program, np.zeros(4), 1, MOTORS)
    with pytest.raises(SpecError, match="registered already"):
        callback.register(MODEL, data, program, np.zeros(4), 1, MOTORS)
    for torque in ([1.0], [0.0, np.nan]):
        with pytest.raises(SpecError, match="2 finite values"):
            entry.apply(torque)


def test_a_second_dispatcher_is_refused(callback):
    with pytest.raises(SpecError, match="CONTROL_CALLBACK"):
        ControlCallback().install()


def test_a_python_callback_is_refused():
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        with pytest.raises(SpecError, match="Python function"):
            CONTROL_CALLBACK.install()
        assert not CONTROL_CALLBACK.installed
    finally:
        mujoco.set_mjcb_control(None)


def test_program_source_keyed_by_its_dependencies(program):
    """The generated program is named by a hash of what it depends on: the same kernel
    gives the same key; a further dependency, another."""
    key = program_key(toy_tick, toy_drive)
    assert program.key == key != program_key(toy_tick, toy_drive, depends=[threading])
    assert key != program_key(toy_tick)
    assert (default_cache_dir() / f"program_{key}.py").is_file()
    with pytest.raises(SpecError, match="top-level function"):
        program_key(njit(lambda s, t, e, x, u: None))
