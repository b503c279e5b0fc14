"""The compiled halves of one fused control tick (numba, ``cache=True``).

Imported only by :mod:`gimbal_sim.fused`, and only when numba is installed.
The kernels that call one another stay in this one module: numba's cache
checks a kernel's own file only, so a helper edited in another file would
leave its callers' cached machine code stale.
Each kernel evaluates, row by row and in the general path's order of
operations, what the shipped stages compute with NumPy (see the docstrings
there for the math): :func:`before_physics` the carrier servo controls,
:func:`after_physics` sensors → Kalman filter → PI/PID. They read and write
the stages' own arrays in place, so the stage objects stay truthful.

A kernel returns a status instead of raising: anything it does not handle
(a diverged gimbal, a non-finite measurement or controller input, a control
beyond MuJoCo's bound) stops it before it changes the state concerned, and
the caller hands the rest of the tick to the stages' Python code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import literal_unroll, njit

# plain numbers frozen into the cached machine code: MuJoCo's bound, and codes that
# are positions in control.rate.ANTI_WINDUP (append a mode there, never reorder)
from gimbal_sim.control.rate import ANTI_WINDUP_CODES
from gimbal_sim.plant.gimbal_plant import MAX_CONTROL

OK, HAND_OVER, UNSTABLE, NONFINITE_MEASUREMENT, NONFINITE_CONTROLLER_INPUT = range(5)
"""Kernel statuses: done, or where the caller takes over (see each kernel)."""

_BACK_CALCULATION = ANTI_WINDUP_CODES["back_calculation"]
_CONDITIONAL = ANTI_WINDUP_CODES["conditional"]


@njit(cache=True)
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


@njit(cache=True)
def _scratch(components):
    """Room for the sines and cosines of the profile component with the most tones."""
    size = 0
    for component in literal_unroll(components):
        size = max(size, 2 * component[1].size)
    return np.empty(size)


@njit(cache=True)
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


@njit(cache=True)
def before_physics(
    diverged,
    age,
    age_range,
    time,
    applied,
    carrier,
    ff_velocity,
    ff_acceleration,
    ff_offset,
    servo_columns,
    motor_columns,
    ctrl,
):
    """Servo and motor controls of every gimbal into ``ctrl`` (B, nu), before ``mj_step``.

    Carrier reference (q_r, q̇_r, q̈_r) at ``time`` (B,) from the carrier's
    sine-sum components, then u = q_r + (k_v/k_p)·q̇_r + c_a·q̈_r + b/k_p
    (``GimbalPlant.carrier_control``); ``applied`` (B, 2) N·m goes to the
    motors. ``age_range`` (2,) receives the youngest and oldest filter age.

    Returns :data:`HAND_OVER`, with ``ctrl`` untouched, for a diverged
    gimbal or a control not below MuJoCo's bound: the general path runs that
    tick (and names the offending control).
    """
    batch = time.shape[0]
    for i in range(batch):
        if diverged[i]:
            return HAND_OVER
    servo = np.empty((batch, ff_offset.size))
    p, v, acc = np.empty(ff_offset.size), np.empty(ff_offset.size), np.empty(ff_offset.size)
    scratch = _scratch(carrier)
    for i in range(batch):
        for a in range(applied.shape[1]):
            if not abs(applied[i, a]) < MAX_CONTROL:
                return HAND_OVER
        _profile_row(time[i], i, carrier, p, v, acc, scratch)
        for c in range(ff_offset.size):
            u = p[c] + ff_velocity[c] * v[c] + ff_acceleration[c] * acc[c] + ff_offset[c]
            if not abs(u) < MAX_CONTROL:
                return HAND_OVER
            servo[i, c] = u
    for i in range(batch):
        for c in range(servo_columns.size):
            ctrl[i, servo_columns[c]] = servo[i, c]
        for a in range(motor_columns.size):
            ctrl[i, motor_columns[a]] = applied[i, a]
    age_range[0] = age.min()
    age_range[1] = age.max()
    return OK


@njit(cache=True)
def _sensor_row(
    row,
    true,
    force,
    matrix,
    g_sensitivity,
    offset,
    bias,
    turn_on_bias,
    noise,
    ramp_step,
    tick,
    ramp_sign,
    b,
    a,
    zi,
    fresh,
    zi_unit,
    limits,
    x,
    out,
):
    """One tick of a 3-axis sensor row (``_InertialSensorModel._run`` at D = 1, no delay).

    x = M·u + (b + b₀) + G·f + offset + n + (R/f_s)·k·ε_R, then the Butterworth
    section in transposed direct form II (``filter_sample``; ``b`` empty: none),
    its state first set to the steady state of x on a row's first tick after a
    reset (``fresh``, cleared here; ``zi_unit`` = ``lfilter_zi(b, a)``), then
    saturation at ±range and rounding to the LSB (half to even, as
    ``np.round``), clamped to the largest code within the range. Zero-sized
    ``matrix``, ``g_sensitivity`` or ``offset`` mean the term is absent.
    ``limits`` = (range, lsb, largest code); 0 or inf turns a step off.
    ``x`` (3,) is scratch.
    """
    for c in range(3):
        if matrix.size:
            s = 0.0
            for j in range(3):
                s += true[j] * matrix[c, j]
            x[c] = s
        else:
            x[c] = true[c]
        x[c] = x[c] + (bias[c] + turn_on_bias[row, c])
        if g_sensitivity.size:
            s = 0.0
            for j in range(3):
                s += force[j] * g_sensitivity[c, j]
            x[c] += s
        if offset.size:
            x[c] += offset[c]
        x[c] += noise[c]
        if ramp_step > 0:
            x[c] += ramp_step * tick[row] * ramp_sign[row, c]
    if b.size:
        last = zi.shape[1] - 1
        if fresh[row]:
            for c in range(3):
                for k in range(last + 1):
                    zi[row, k, c] = zi_unit[k] * x[c]
        for c in range(3):
            u = x[c]
            y = zi[row, 0, c] + b[0] * u
            for k in range(last):
                zi[row, k, c] = zi[row, k + 1, c] + u * b[k + 1] - y * a[k + 1]
            zi[row, last, c] = u * b[last + 1] - y * a[last + 1]
            x[c] = y
    full_scale, lsb, code = limits[0], limits[1], limits[2]
    for c in range(3):
        v = x[c]
        if 0 < full_scale < math.inf:
            v = min(max(v, -full_scale), full_scale)
        if 0 < lsb < math.inf:
            v = lsb * min(max(np.rint(v / lsb), -code), code)
        out[c] = v
    tick[row] += 1
    fresh[row] = False


@njit(cache=True)
def after_physics(
    sensordata,
    qacc,
    warnings,
    previous_warnings,
    instability,
    acc_dofs,
    time,
    rows,
    accelerations,
    angular_acceleration,
    los_angles,
    truth_columns,
    # gyro: columns of the true rate and specific force in a sensordata row
    gyro_columns,
    gyro_matrix,
    gyro_g_sensitivity,
    gyro_bias,
    gyro_turn_on,
    gyro_noise,
    gyro_position,
    gyro_ramp,
    gyro_tick,
    gyro_sign,
    gyro_b,
    gyro_a,
    gyro_zi,
    gyro_fresh,
    gyro_zi_unit,
    gyro_limits,
    # accelerometers: four rows per gimbal, columns of their specific forces
    pair_columns,
    accel_matrix,
    accel_offset,
    accel_bias,
    accel_turn_on,
    accel_noise,
    accel_position,
    accel_ramp,
    accel_tick,
    accel_sign,
    accel_b,
    accel_a,
    accel_zi,
    accel_fresh,
    accel_zi_unit,
    accel_limits,
    encoder_columns,
    encoder_resolution,
    # Kalman filter
    geometry,
    z_columns,
    x,
    age,
    at,
    ct,
    knot_ages,
    knots,
    knot_count,
    frozen,
    frozen_age,
    frozen_gain,
    select,
    blank,
    # command profile (at ``time``) and controller
    offset,
    command_profile,
    kp,
    ki,
    kt,
    decay,
    derivative_gain,
    limit,
    anti_windup,
    derivative_on_error,
    secant_limit,
    dt,
    integral,
    derivative,
    previous,
    # outputs
    gyro,
    pairs,
    encoder,
    estimate,
    rejected,
    command,
    torque,
):
    """Sensors, filter and controller of one tick, from the plant's sensordata ``rows``.

    Sensors (per ``_sensor_row``): the gyro on IMU rate and specific force,
    the four pair accelerometers of each gimbal (their x reading), the
    encoders ``res·round(q/res)`` (exact when res = 0).

    Kalman filter (``FusionKalmanFilter.step``), per gimbal: z from
    θ = asin(clip(−(a₊ + a₋)/(2g), ±1)), α = (a₊ − a₋)/(2d) and the gyro's
    (z, y) rates; x⁻ = A x, ν = z − C x⁻, x ← x⁻ + K_age ν with K_age the
    schedule's piecewise-linear gain (K_∞ from the frozen age on); the
    estimate x·S + blank.

    Controller (``RateController.step``), per gimbal and axis: e = r − ω̂,
    D ← decay·D + k_d'·(s − s₋₁), v = k_p e + I + D, secant scale
    s_az = 1/cos(clip(el, ±lim)), bound L/s, u = clip(v, ±L/s), the
    anti-windup's integral update, torque s·u.

    Truth: ``sensordata`` and ``qacc`` (the live MjData arrays, or their
    stack) copied into ``rows`` and ``accelerations`` (of ``acc_dofs``), the
    IMU-frame angular acceleration Rᵀα and the line of sight
    (atan2(x_y, x_x), −asin(clip(x_z, ±1))) of the payload's x axis.

    Returns :data:`OK`, or where it stopped: :data:`UNSTABLE` (one of
    MuJoCo's instability warnings, columns ``instability`` = (start, stop),
    counted up from ``previous_warnings``, or a non-finite output; nothing
    changed), :data:`NONFINITE_MEASUREMENT` (truth and sensors done, filter
    untouched), :data:`NONFINITE_CONTROLLER_INPUT` (filter done, controller
    untouched).
    """
    batch = rows.shape[0]
    for i in range(batch):
        # MuJoCo reset an unstable data with a warning, or an output is non-finite
        for w in range(instability[0], instability[1]):
            if warnings[i, w] > previous_warnings[i, w]:
                return UNSTABLE
        for j in range(sensordata.shape[1]):
            if not math.isfinite(sensordata[i, j]):
                return UNSTABLE
    previous_warnings[:] = warnings
    axes_start, angacc_start = truth_columns[0], truth_columns[1]
    for i in range(batch):
        rows[i] = sensordata[i]
        for j in range(acc_dofs.size):
            accelerations[i, j] = qacc[i, acc_dofs[j]]
        # rows of the payload's axes in the world: x (the line of sight), y, z
        axes = rows[i, axes_start : axes_start + 9].reshape((3, 3))
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += axes[j, k] * rows[i, angacc_start + k]
            angular_acceleration[i, j] = s
        los_angles[i, 0] = math.atan2(axes[0, 1], axes[0, 0])
        los_angles[i, 1] = -math.asin(min(max(axes[0, 2], -1.0), 1.0))
    empty, no_matrix = np.empty(0), np.empty((0, 0))
    sample, reading = np.empty(3), np.empty(3)
    for i in range(batch):
        r = rows[i]
        _sensor_row(
            i,
            r[gyro_columns[0] : gyro_columns[0] + 3],
            r[gyro_columns[1] : gyro_columns[1] + 3],
            gyro_matrix,
            gyro_g_sensitivity,
            empty,
            gyro_bias,
            gyro_turn_on,
            gyro_noise[i, gyro_position],
            gyro_ramp,
            gyro_tick,
            gyro_sign,
            gyro_b,
            gyro_a,
            gyro_zi,
            gyro_fresh,
            gyro_zi_unit,
            gyro_limits,
            sample,
            gyro[i],
        )
        for k in range(4):
            member = 4 * i + k
            start = pair_columns + 3 * k
            _sensor_row(
                member,
                r[start : start + 3],
                empty,
                accel_matrix,
                no_matrix,
                accel_offset[k] if accel_offset.size else empty,
                accel_bias,
                accel_turn_on,
                accel_noise[member, accel_position],
                accel_ramp,
                accel_tick,
                accel_sign,
                accel_b,
                accel_a,
                accel_zi,
                accel_fresh,
                accel_zi_unit,
                accel_limits,
                sample,
                reading,
            )
            pairs[i, k // 2, k % 2] = reading[0]
        for axis in range(2):
            q = r[encoder_columns + axis]
            if encoder_resolution > 0:
                q = encoder_resolution * np.rint(q / encoder_resolution)
            encoder[i, axis] = q

    # the filter's measurement vectors, screened before any filter state changes
    m = z_columns.size
    z = np.empty((batch, m))
    candidate = np.empty(6)
    distance, gravity = geometry[0:2], geometry[2]
    any_rejected = False
    for i in range(batch):
        for axis in range(2):
            plus, minus = pairs[i, axis, 0], pairs[i, axis, 1]
            sine = (plus + minus) * (-0.5 / gravity)
            candidate[axis] = math.nan if axis == 0 else math.asin(min(max(sine, -1.0), 1.0))
            candidate[4 + axis] = (plus - minus) / (2.0 * distance[axis])
        candidate[2] = gyro[i, 2]
        candidate[3] = gyro[i, 1]
        rejected[i] = False
        for j in range(m):
            z[i, j] = candidate[z_columns[j]]
            if not math.isfinite(z[i, j]):
                rejected[i] = True
        any_rejected |= rejected[i]
    if any_rejected:
        return NONFINITE_MEASUREMENT

    n = x.shape[1]
    prior = np.empty(n)
    innovation = np.empty(m)
    for i in range(batch):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += x[i, k] * at[k, j]
            prior[j] = s
        for j in range(m):
            s = 0.0
            for k in range(n):
                s += prior[k] * ct[k, j]
            innovation[j] = z[i, j] - s
        if frozen or (frozen_age >= 0 and age[i] >= frozen_age):
            for j in range(n):
                s = 0.0
                for k in range(m):
                    s += frozen_gain[j, k] * innovation[k]
                x[i, j] = prior[j] + s
        else:
            # the last knot at or before the age (bisect_right − 1, as GainSchedule.gain)
            low, high = 0, knot_count
            while low < high:
                middle = (low + high) // 2
                if knot_ages[middle] <= age[i]:
                    low = middle + 1
                else:
                    high = middle
            knot = low - 1
            since = float(age[i] - knot_ages[knot])
            for j in range(n):
                s = 0.0
                for k in range(m):
                    s += (knots[knot, 0, j, k] + since * knots[knot, 1, j, k]) * innovation[k]
                x[i, j] = prior[j] + s
        age[i] += 1
        for c in range(select.shape[1]):
            s = 0.0
            for k in range(n):
                s += x[i, k] * select[k, c]
            estimate[i, c] = s + blank[c]

    width = command.shape[1]
    p, v, acc = np.empty(width), np.empty(width), np.empty(width)
    scratch = _scratch(command_profile)
    for i in range(batch):
        _profile_row(time[i], i, command_profile, p, v, acc, scratch)
        for axis in range(width):
            command[i, axis] = p[axis] + offset[i, axis] if offset.size else p[axis]
            if not (math.isfinite(command[i, axis]) and math.isfinite(estimate[i, axis])):
                return NONFINITE_CONTROLLER_INPUT
        if secant_limit > 0 and not math.isfinite(encoder[i, 1]):
            return NONFINITE_CONTROLLER_INPUT

    kp2, ki2, kt2 = np.atleast_2d(kp), np.atleast_2d(ki), np.atleast_2d(kt)
    gain2 = np.atleast_2d(derivative_gain)
    # the general path skips the derivative update only where it would stay exactly zero
    update_derivative = False
    for i in range(batch):
        for axis in range(2):
            if gain2[i if gain2.shape[0] > 1 else 0, axis] != 0 or derivative[i, axis] != 0:
                update_derivative = True
    for i in range(batch):
        g = i if kp2.shape[0] > 1 else 0
        gi = i if ki2.shape[0] > 1 else 0
        gt = i if kt2.shape[0] > 1 else 0
        gd = i if gain2.shape[0] > 1 else 0
        scale = 1.0
        if secant_limit > 0:
            scale = 1.0 / math.cos(min(max(encoder[i, 1], -secant_limit), secant_limit))
        for axis in range(2):
            rate = estimate[i, axis]
            error = command[i, axis] - rate
            signal = error if derivative_on_error else -rate
            if update_derivative:
                derivative[i, axis] = decay[axis] * derivative[i, axis] + gain2[gd, axis] * (
                    signal - previous[i, axis]
                )
            previous[i, axis] = signal
            unsaturated = kp2[g, axis] * error + integral[i, axis] + derivative[i, axis]
            s = scale if axis == 0 else 1.0
            bound = limit[axis] / s if secant_limit > 0 else limit[axis]
            output = min(max(unsaturated, -bound), bound)
            if anti_windup == _BACK_CALCULATION:
                integral[i, axis] += dt * (
                    ki2[gi, axis] * error + kt2[gt, axis] * (output - unsaturated)
                )
            elif anti_windup == _CONDITIONAL:
                hold = output != unsaturated and error * unsaturated > 0
                integral[i, axis] += 0.0 if hold else dt * ki2[gi, axis] * error
            else:
                integral[i, axis] += dt * ki2[gi, axis] * error
            torque[i, axis] = output * s if secant_limit > 0 else output
    return OK
