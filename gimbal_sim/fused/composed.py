"""The fused control tick as a composition of per-stage row kernels (:mod:`gimbal_sim.kernels`).

Kernels run around each of a tick's physics steps
(:meth:`~gimbal_sim.plant.gimbal_plant.GimbalPlant.step_gimbals`):
:func:`before_physics` (carrier reference → the plant's
:func:`~gimbal_sim.plant.gimbal_plant.controls_row`) before, :func:`sense` after
each step but the last, and :func:`after_physics` after the last. They chain one
kernel per stage, each a loop over the rows (gimbals) of a row kernel that
takes the stage's arrays as a NamedTuple:

1. :func:`plant_rows`: the plant's divergence check
   (:func:`~gimbal_sim.plant.gimbal_plant.unstable_row`) and truth
   (:func:`~gimbal_sim.plant.gimbal_plant.record_row`);
2. :func:`sensor_rows`: gyro, pair accelerometers and encoders;
3. :func:`filter_rows`: the fusion Kalman filter;
4. :func:`control_rows`: the command profile and the PI/PID rate controller.

Each evaluates, row by row and in the general path's order of operations,
what the stage computes (see the docstrings there for the math). A stage
kernel that meets what it does not handle returns a status before changing
the state concerned, and the caller hands the rest of the tick to the
stages' Python code. The plant's kernels are its own (the general path runs
them too); the sensors', filter's, controller's and profiles' are here until
their modules own them (their arrays come from :mod:`gimbal_sim.fused.stage_arrays`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import literal_unroll

from gimbal_sim.kernels import (
    HAND_OVER,
    NONFINITE_CONTROLLER_INPUT,
    NONFINITE_MEASUREMENT,
    OK,
    UNSTABLE,
    kernel,
)
from gimbal_sim.plant.gimbal_plant import controls_row, record_row, unstable_row


@kernel
def _sine_sum_add(t, row, weights, omega, channels, position, velocity, acceleration, scratch):
    """Add p, v, a of one sine-sum component at time ``t`` (s) to one row's channels.

    [sin ωₖt, cos ωₖt]ₖ · W = (p, v, a) (``gimbal_sim.profiles.sinusoids.sine_sum``);
    W's columns are (p, v, a) × the component's n channels. ``scratch`` holds
    at least 2K values (the kernels allocate once per call, not per row).
    """
    w = weights[row if weights.shape[0] > 1 else 0]
    tones = omega.size
    n = channels.size
    for k in range(tones):
        scratch[k] = math.sin(t * omega[k])
        scratch[tones + k] = math.cos(t * omega[k])
    for c in range(n):
        for kind in range(3):
            column = kind * n + c
            total = 0.0
            for k in range(2 * tones):
                total += scratch[k] * w[k, column]
            if kind == 0:
                position[channels[c]] += total
            elif kind == 1:
                velocity[channels[c]] += total
            else:
                acceleration[channels[c]] += total


@kernel
def _scratch(components):
    """Room for the sines and cosines of the profile component with the most tones."""
    size = 0
    for component in literal_unroll(components):
        size = max(size, 2 * component[1].size)
    return np.empty(size)


@kernel
def _profile_row(t, row, components, position, velocity, acceleration, scratch):
    """p, v, a (each (width,), overwritten) of a profile at ``t``: the sum, in order, of
    its sine-sum components, each (weights, ωₖ, channels). ``literal_unroll``: the
    components' weights may differ in memory layout, so the tuple is heterogeneous."""
    position[:] = 0.0
    velocity[:] = 0.0
    acceleration[:] = 0.0
    for component in literal_unroll(components):
        weights, omega, channels = component
        _sine_sum_add(t, row, weights, omega, channels, position, velocity, acceleration, scratch)


@kernel
def _sensor_row(sensor, row, true, force, offset, x, out):
    """One tick of a 3-axis sensor row (``_InertialSensorModel._run`` at D = 1, no delay).

    x = M·u + (b + b₀) + G·f + offset + n + (R/f_s)·k·ε_R, then the Butterworth
    section in transposed direct form II (``filter_sample``; ``b`` empty: none),
    its state first set to the steady state of x on a row's first tick after a
    reset (``fresh``, cleared here; ``zi_unit`` = ``lfilter_zi(b, a)``), then
    saturation at ±range and rounding to the LSB (half to even, as
    ``np.round``), clamped to the largest code within the range. Zero-sized
    ``matrix``, ``g_sensitivity`` or ``offset`` mean the term is absent.
    ``limits`` = (range, lsb, largest code); 0 or inf turns a step off.
    ``x`` (3,) is scratch; ``sensor`` a :class:`~gimbal_sim.fused.stage_arrays.SensorArrays`.
    """
    matrix, g_sensitivity = sensor.matrix, sensor.g_sensitivity
    noise = sensor.noise[row, sensor.position]
    for c in range(3):
        if matrix.size:
            s = 0.0
            for j in range(3):
                s += true[j] * matrix[c, j]
            x[c] = s
        else:
            x[c] = true[c]
        x[c] = x[c] + (sensor.bias[c] + sensor.turn_on_bias[row, c])
        if g_sensitivity.size:
            s = 0.0
            for j in range(3):
                s += force[j] * g_sensitivity[c, j]
            x[c] += s
        if offset.size:
            x[c] += offset[c]
        x[c] += noise[c]
        if sensor.ramp > 0:
            x[c] += sensor.ramp * sensor.tick[row] * sensor.ramp_sign[row, c]
    if sensor.b.size:
        _butterworth_row(sensor, row, x)
    full_scale, lsb, code = sensor.limits[0], sensor.limits[1], sensor.limits[2]
    for c in range(3):
        v = x[c]
        if 0 < full_scale < math.inf:
            v = min(max(v, -full_scale), full_scale)
        if 0 < lsb < math.inf:
            v = lsb * min(max(np.rint(v / lsb), -code), code)
        out[c] = v
    sensor.tick[row] += 1
    sensor.fresh[row] = False


@kernel
def _butterworth_row(sensor, row, x):
    """The Butterworth section of one sensor row on ``x`` (3,), in place (transposed
    direct form II; its state set to x's steady state on a fresh row)."""
    zi, b, a = sensor.zi, sensor.b, sensor.a
    last = zi.shape[1] - 1
    if sensor.fresh[row]:
        for c in range(3):
            for k in range(last + 1):
                zi[row, k, c] = sensor.zi_unit[k] * x[c]
    for c in range(3):
        u = x[c]
        y = zi[row, 0, c] + b[0] * u
        for k in range(last):
            zi[row, k, c] = zi[row, k + 1, c] + u * b[k + 1] - y * a[k + 1]
        zi[row, last, c] = u * b[last + 1] - y * a[last + 1]
        x[c] = y


@kernel
def before_physics(plant, carrier, applied, age, age_range):
    """Servo and motor controls of every gimbal into ``plant.ctrl`` (B, nu), before ``mj_step``.

    Carrier reference (q_r, q̇_r, q̈_r) at the plant's time from the carrier's
    sine-sum components, then the plant's :func:`controls_row` with the torques
    ``applied`` (B, 2) N·m. ``age_range`` (2,) receives the youngest and oldest
    filter age (``age`` (B,)).

    Returns :data:`HAND_OVER` for a diverged gimbal or a control not below
    MuJoCo's bound: the general path runs that tick (and names the offending
    control), rewriting every control.
    """
    batch = applied.shape[0]
    for i in range(batch):
        if plant.diverged[i]:
            return HAND_OVER
    width = plant.servo_columns.size
    p, v, acc = np.empty(width), np.empty(width), np.empty(width)
    scratch = _scratch(carrier)
    for i in range(batch):
        _profile_row(plant.time[i], i, carrier, p, v, acc, scratch)
        status = controls_row(plant, i, p, v, acc, applied[i])
        if status != OK:
            return status
    age_range[0] = age.min()
    age_range[1] = age.max()
    return OK


@kernel
def plant_rows(plant, sensordata, qacc, warnings, truth):
    """The plant's end of a step: :data:`UNSTABLE`, changing nothing, where a gimbal went
    unstable (:func:`unstable_row`); else every row's truth (:func:`record_row`) from
    ``sensordata``, ``qacc`` and ``warnings`` (B, n) each."""
    batch = sensordata.shape[0]
    for i in range(batch):
        if unstable_row(plant, i, sensordata[i], warnings[i]) != OK:
            return UNSTABLE
    for i in range(batch):
        record_row(plant, i, sensordata[i], qacc[i], warnings[i], truth)
    return OK


@kernel
def sensor_rows(suite, gyro, accel, truth, out):
    """Every gimbal's measurement from its truth row: the gyro on the IMU rate and
    specific force, the four pair accelerometers (their x reading), the encoders
    ``res·round(q/res)`` (exact when res = 0); into ``out.gyro``, ``out.pairs``,
    ``out.encoder``."""
    empty = np.empty(0)
    sample, reading = np.empty(3), np.empty(3)
    start, force = suite.gyro_columns[0], suite.gyro_columns[1]
    for i in range(truth.rows.shape[0]):
        r = truth.rows[i]
        _sensor_row(
            gyro, i, r[start : start + 3], r[force : force + 3], empty, sample, out.gyro[i]
        )
        for k in range(4):
            column = suite.pair_start + 3 * k
            offset = accel.offset[k] if accel.offset.size else empty
            _sensor_row(accel, 4 * i + k, r[column : column + 3], empty, offset, sample, reading)
            out.pairs[i, k // 2, k % 2] = reading[0]
        for axis in range(2):
            q = r[suite.encoder_start + axis]
            if suite.encoder_resolution > 0:
                q = suite.encoder_resolution * np.rint(q / suite.encoder_resolution)
            out.encoder[i, axis] = q


@kernel
def _measurement_row(kalman, i, gyro, pairs, z, candidate):
    """Gimbal ``i``'s measurement vector ``z`` (m,): θ = asin(clip(−(a₊ + a₋)/(2g), ±1)),
    α = (a₊ − a₋)/(2d) and the gyro's (z, y) rates, in the model's order; True where
    one of them is not finite (the filter then only predicts: the general path's)."""
    distance, gravity = kalman.geometry[0:2], kalman.geometry[2]
    for axis in range(2):
        plus, minus = pairs[axis, 0], pairs[axis, 1]
        sine = (plus + minus) * (-0.5 / gravity)
        candidate[axis] = math.nan if axis == 0 else math.asin(min(max(sine, -1.0), 1.0))
        candidate[4 + axis] = (plus - minus) / (2.0 * distance[axis])
    candidate[2] = gyro[2]
    candidate[3] = gyro[1]
    rejected = False
    for j in range(z.size):
        z[j] = candidate[kalman.z_columns[j]]
        if not math.isfinite(z[j]):
            rejected = True
    return rejected


@kernel
def _gain_row(kalman, i, innovation, prior):
    """x ← x⁻ + K_age ν of gimbal ``i``: K∞ from the frozen age on, else the schedule's
    piecewise-linear gain at the last knot at or before the age (bisect_right − 1, as
    ``GainSchedule.gain``)."""
    n, m, age = prior.size, innovation.size, kalman.age[i]
    if kalman.frozen or (kalman.frozen_age >= 0 and age >= kalman.frozen_age):
        for j in range(n):
            s = 0.0
            for k in range(m):
                s += kalman.frozen_gain[j, k] * innovation[k]
            kalman.x[i, j] = prior[j] + s
        return
    low, high = 0, kalman.knot_count
    while low < high:
        middle = (low + high) // 2
        if kalman.knot_ages[middle] <= age:
            low = middle + 1
        else:
            high = middle
    knot = low - 1
    since = float(age - kalman.knot_ages[knot])
    knots = kalman.knots
    for j in range(n):
        s = 0.0
        for k in range(m):
            s += (knots[knot, 0, j, k] + since * knots[knot, 1, j, k]) * innovation[k]
        kalman.x[i, j] = prior[j] + s


@kernel
def _kalman_row(kalman, i, z, prior, innovation, estimate):
    """One update of gimbal ``i`` (``FusionKalmanFilter.step``): x⁻ = A x, ν = z − C x⁻,
    x ← x⁻ + K ν (:func:`_gain_row`), its age + 1, the estimate x·S + blank."""
    x, n = kalman.x, prior.size
    for j in range(n):
        s = 0.0
        for k in range(n):
            s += x[i, k] * kalman.at[k, j]
        prior[j] = s
    for j in range(innovation.size):
        s = 0.0
        for k in range(n):
            s += prior[k] * kalman.ct[k, j]
        innovation[j] = z[j] - s
    _gain_row(kalman, i, innovation, prior)
    kalman.age[i] += 1
    for c in range(kalman.select.shape[1]):
        s = 0.0
        for k in range(n):
            s += x[i, k] * kalman.select[k, c]
        estimate[c] = s + kalman.blank[c]


@kernel
def filter_rows(kalman, out):
    """The fusion Kalman filter of every gimbal on ``out.gyro`` and ``out.pairs``, into
    ``out.estimate`` and ``out.rejected``. The measurements are screened first:
    :data:`NONFINITE_MEASUREMENT`, the filter untouched, where one is not finite."""
    batch, m = out.gyro.shape[0], kalman.z_columns.size
    z = np.empty((batch, m))
    candidate = np.empty(6)
    any_rejected = False
    for i in range(batch):
        out.rejected[i] = _measurement_row(kalman, i, out.gyro[i], out.pairs[i], z[i], candidate)
        any_rejected |= out.rejected[i]
    if any_rejected:
        return NONFINITE_MEASUREMENT
    prior, innovation = np.empty(kalman.x.shape[1]), np.empty(m)
    for i in range(batch):
        _kalman_row(kalman, i, z[i], prior, innovation, out.estimate[i])
    return OK


@kernel
def _rate_row(rate, i, command, estimate, elevation, update_derivative, torque):
    """One tick of gimbal ``i``'s rate controller (``RateController.step``), per axis:
    e = r − ω̂, D ← decay·D + k_d'·(s − s₋₁), v = k_p e + I + D, secant scale
    s_az = 1/cos(clip(el, ±lim)), bound L/s, u = clip(v, ±L/s), the anti-windup's
    integral update, torque s·u."""
    kp, ki, kt, gain = rate.kp, rate.ki, rate.kt, rate.derivative_gain
    g = i if kp.shape[0] > 1 else 0
    gi = i if ki.shape[0] > 1 else 0
    gt = i if kt.shape[0] > 1 else 0
    gd = i if gain.shape[0] > 1 else 0
    secant = rate.secant_limit
    scale = 1.0
    if secant > 0:
        scale = 1.0 / math.cos(min(max(elevation, -secant), secant))
    for axis in range(2):
        error = command[axis] - estimate[axis]
        signal = error if rate.derivative_on_error else -estimate[axis]
        if update_derivative:
            rate.derivative[i, axis] = rate.decay[axis] * rate.derivative[i, axis] + gain[
                gd, axis
            ] * (signal - rate.previous[i, axis])
        rate.previous[i, axis] = signal
        unsaturated = kp[g, axis] * error + rate.integral[i, axis] + rate.derivative[i, axis]
        s = scale if axis == 0 else 1.0
        bound = rate.limit[axis] / s if secant > 0 else rate.limit[axis]
        output = min(max(unsaturated, -bound), bound)
        if rate.anti_windup == 0:
            rate.integral[i, axis] += rate.dt * (
                ki[gi, axis] * error + kt[gt, axis] * (output - unsaturated)
            )
        elif rate.anti_windup == 1:
            hold = output != unsaturated and error * unsaturated > 0
            rate.integral[i, axis] += 0.0 if hold else rate.dt * ki[gi, axis] * error
        else:
            rate.integral[i, axis] += rate.dt * ki[gi, axis] * error
        torque[axis] = output * s if secant > 0 else output


@kernel
def control_rows(command_profile, offset, rate, time, out):
    """The rate command (the command profile at ``time`` (B,) plus ``offset``, (B, 2) or
    empty) and the rate controller of every gimbal, into ``out.command`` and
    ``out.torque``. :data:`NONFINITE_CONTROLLER_INPUT`, the controller untouched,
    where a command, a rate estimate or (with secant compensation) the elevation
    encoder is not finite."""
    batch, width = out.command.shape
    p, v, acc = np.empty(width), np.empty(width), np.empty(width)
    scratch = _scratch(command_profile)
    for i in range(batch):
        _profile_row(time[i], i, command_profile, p, v, acc, scratch)
        for axis in range(width):
            out.command[i, axis] = p[axis] + offset[i, axis] if offset.size else p[axis]
            if not (math.isfinite(out.command[i, axis]) and math.isfinite(out.estimate[i, axis])):
                return NONFINITE_CONTROLLER_INPUT
        if rate.secant_limit > 0 and not math.isfinite(out.encoder[i, 1]):
            return NONFINITE_CONTROLLER_INPUT
    # the general path skips the derivative update only where it would stay exactly zero
    gain = rate.derivative_gain
    update_derivative = False
    for i in range(batch):
        for axis in range(2):
            if gain[i if gain.shape[0] > 1 else 0, axis] != 0 or rate.derivative[i, axis] != 0:
                update_derivative = True
    for i in range(batch):
        _rate_row(
            rate,
            i,
            out.command[i],
            out.estimate[i],
            out.encoder[i, 1],
            update_derivative,
            out.torque[i],
        )
    return OK


@kernel
def sense(plant, sensordata, qacc, warnings, truth, suite, gyro, accel, out):
    """The plant and the sensors after one ``mj_step``: :data:`UNSTABLE`, nothing changed
    (:func:`plant_rows`), or :data:`OK` with ``truth`` and the measurement in ``out``."""
    status = plant_rows(plant, sensordata, qacc, warnings, truth)
    if status == OK:
        sensor_rows(suite, gyro, accel, truth, out)
    return status


@kernel
def decide(kalman, command, offset, rate, time, out):
    """The filter and the controller on the measurement in ``out``: :data:`OK`, or
    :data:`NONFINITE_MEASUREMENT` (filter untouched), :data:`NONFINITE_CONTROLLER_INPUT`
    (filter done, controller untouched)."""
    status = filter_rows(kalman, out)
    if status != OK:
        return status
    return control_rows(command, offset, rate, time, out)


@kernel
def after_physics(
    plant,
    sensordata,
    qacc,
    warnings,
    truth,
    suite,
    gyro,
    accel,
    kalman,
    command,
    offset,
    rate,
    out,
):
    """A tick's last physics step's end (module docstring): :func:`sense`, then
    :func:`decide`; :data:`OK` or the status of the one that stopped."""
    status = sense(plant, sensordata, qacc, warnings, truth, suite, gyro, accel, out)
    if status != OK:
        return status
    return decide(kalman, command, offset, rate, truth.time, out)
