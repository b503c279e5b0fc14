"""The row kernels of the gyroscope and accelerometer models
(:mod:`gimbal_sim.sensors.models`): the state they read and update, one tick of one
sensor row, and the per-sample IIR filter they share with :func:`filter_sample`.

A tick of one sensor row (one gimbal's gyro, or one
accelerometer) is one compiled function, which both paths execute (the
stage-kernel contract of :mod:`gimbal_sim.kernels`)::

    sensor_row(state, row, true, force, offset, out) -> status

``state`` is the model's :meth:`~gimbal_sim.sensors.models.GyroModel.kernel_state` (an
:class:`InertialSensorState`), ``true`` (3,) the true input, ``force`` (3,)
the specific force for the gyro's g-sensitivity (empty: no such term, as
without a g-sensitivity), ``offset`` (3,) added with the bias (empty: none), ``out``
(3,) the measurement, written; every array float64, ``out`` distinct from the
inputs. It returns :data:`~gimbal_sim.kernels.OK`, or
:data:`~gimbal_sim.kernels.HAND_OVER` with nothing changed where a noise
stream has no sample ready for the row: a caller of the kernel first calls the
model's :meth:`~gimbal_sim.sensors.models.GyroModel.ensure` for the ticks it
will run (which refills in Python, from the same generators, and says when
:meth:`~gimbal_sim.sensors.models.GyroModel.kernel_state` must be taken again).
The model's own :meth:`~gimbal_sim.sensors.models.GyroModel.run` is that, over
rows and ticks; :class:`~gimbal_sim.sensors.suite.SensorSuite` composes it
with the encoders into ``suite_row``. Every per-row array is the row's own, so
rows may run on different threads and at different ticks. The sensor kernels
allocate nothing and are ``@kernel(counted=False)`` (inlined, no reference
counting): a composed tick that calls them should be too, or it pays numba's
reference counting of every array of the state at each of their branches.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gimbal_sim.kernels import HAND_OVER, OK, kernel
from gimbal_sim.sensors.stream import (
    NoiseState,
    noise_advance,
    noise_ready,
    noise_silent,
    noise_value,
)
from gimbal_sim.validation import SpecError


@kernel(counted=False)
def filter_row(b: np.ndarray, a: np.ndarray, zi: np.ndarray, row: int, x: np.ndarray) -> None:
    """One sample x (C,) of the IIR filter (b, a) per channel, in transposed direct form
    II, replaced by the output; the state z = ``zi[row, :, c]`` (lfilter's ``zi`` layout,
    (B, M, C)) updated in place.

    The form that ``scipy.signal.lfilter`` evaluates for an IIR filter, term for
    term and in its order (``a[0] == 1``, ``a`` as long as ``b``; lfilter pads a
    shorter ``a`` with zeros):

    .. math::

        y = z_0 + b_0 u,\\qquad z_i \\leftarrow z_{i+1} + b_{i+1} u - a_{i+1} y,

    with :math:`z_{M} = 0`, so the result equals lfilter's to the last bit
    (tested). (lfilter's FIR path, taken for a one-element ``a``, sums in another
    order: a zero-padded ``a`` here gives the IIR path's numbers instead.)
    """
    last = zi.shape[1] - 1
    for c in range(x.size):
        u = x[c]
        y = zi[row, 0, c] + b[0] * u
        for i in range(last):
            zi[row, i, c] = zi[row, i + 1, c] + u * b[i + 1] - y * a[i + 1]
        zi[row, last, c] = u * b[last + 1] - y * a[last + 1]
        x[c] = y


@kernel(counted=False)
def filter_rows(b: np.ndarray, a: np.ndarray, x: np.ndarray, z: np.ndarray) -> None:
    for row in range(x.shape[0]):
        filter_row(b, a, z, row, x[row, 0])


def filter_sample(b: np.ndarray, a: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """One sample of ``lfilter(b, a, x, axis=1, zi=z)``, with ``z`` updated in place:
    :func:`filter_row` for every row.

    Parameters
    ----------
    b, a : ndarray, shape (M + 1,)
        Numerator and denominator with ``a[0] == 1``, as ``scipy.signal.butter`` gives.
    x : ndarray, shape (B, 1, C)
    z : ndarray, shape (B, M, C)
        Filter state (lfilter's ``zi`` layout along axis 1), float64.

    Returns
    -------
    ndarray, shape (B, 1, C)
    """
    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    order = z.shape[1]
    if b.shape != (order + 1,) or a.shape != (order + 1,) or x.shape[1] != 1:
        raise SpecError(
            f"filter_sample: b {b.shape}, a {a.shape}, x {x.shape}, z {z.shape}; "
            f"b and a must be (M + 1,) for z (B, M, C), x (B, 1, C)"
        )
    if z.dtype != np.float64 or x.shape[0::2] != z.shape[0::2]:
        raise SpecError(f"filter_sample: z {z.dtype} {z.shape} must be float64 (B, M, C)")
    out = np.array(x, dtype=float)
    filter_rows(b, a, out, z)
    return out


class InertialSensorState(NamedTuple):
    """The live arrays of a :class:`~gimbal_sim.sensors.models.GyroModel` or
    :class:`~gimbal_sim.sensors.models.AccelerometerModel` (B rows) that
    :func:`sensor_row` reads and updates; those up to ``decimation`` are fixed between full resets.

    SI units as the model's input (rad/s or m/s²); a zero-sized array turns its term off.
    """

    matrix: np.ndarray
    """(3, 3) diag(1 + s)·A, or (0, 0) where it is the identity."""
    g_matrix: np.ndarray
    """(3, 3) g-sensitivity G, (rad/s)/(m/s²), or (0, 0): none."""
    bias: np.ndarray
    """(3,) constant bias b."""
    ramp_step: float
    """R/f: the ramp's growth per tick (0: no ramp)."""
    b: np.ndarray
    """(M + 1,) the digital filter's numerator (empty: no filter)."""
    a: np.ndarray
    """(M + 1,) its denominator, a[0] = 1, zero-padded to b's length."""
    zi_unit: np.ndarray
    """(M,) ``lfilter_zi(b, a)``: the settled state per unit input."""
    full_scale: float
    """``range`` (0 or inf: no saturation)."""
    lsb: float
    """``lsb`` (0 or inf: no rounding)."""
    code: float
    """The largest code whose value is within the range (inf without a range)."""
    output_rate: float
    """f_o = f/D, Hz (the scale of the angle quantization's difference)."""
    decimation: int
    """D: input ticks per output sample."""
    turn_on_bias: np.ndarray
    """(B, 3) b₀, drawn at reset."""
    ramp_sign: np.ndarray
    """(B, 3) ε_R = ±1."""
    tick: np.ndarray
    """(B,) int64 ticks since each row's reset."""
    fresh: np.ndarray
    """(B,) bool: the row has not ticked since its reset (filter, hold and delay settle)."""
    zi: np.ndarray
    """(B, M, 3) the filter's state (lfilter's ``zi`` layout)."""
    angle_history: np.ndarray
    """(B, D, 3) the last D angle errors e, e_{k−D} at slot k mod D."""
    held: np.ndarray
    """(B, 3) the last output sample (D > 1)."""
    delay_line: np.ndarray
    """(B, L, 3) the last L samples, L = delay·f, y_{k−L} at slot k mod L."""
    rate_noise: NoiseState
    """The rate-noise stream (:data:`~gimbal_sim.sensors.stream.SILENT`: none)."""
    angle_noise: NoiseState
    """The angle-error stream of the quantization Q (SILENT: none)."""


@kernel(counted=False)
def sensor_ready(state: InertialSensorState, row: int) -> bool:
    """Whether both noise streams have a sample ready for ``row``."""
    if not noise_ready(state.rate_noise, row):
        return False
    return noise_ready(state.angle_noise, row)


@kernel(counted=False)
def _limit(v: float, full_scale: float, lsb: float, code: float) -> float:
    """Saturation at ±range and rounding to the LSB (half to even, as ``np.round``), the
    code clamped to ±code; a NaN stays NaN (as through ``np.minimum``/``np.maximum``)."""
    if 0 < full_scale < math.inf:
        if v > full_scale:
            v = full_scale
        elif v < -full_scale:
            v = -full_scale
    if 0 < lsb < math.inf:
        step = np.rint(v / lsb)
        if step > code:
            step = code
        elif step < -code:
            step = -code
        v = lsb * step
    return v


@kernel(counted=False)
def _error_terms(
    state: InertialSensorState,
    row: int,
    true: np.ndarray,
    force: np.ndarray,
    offset: np.ndarray,
    out: np.ndarray,
) -> None:
    """Step 1 into ``out``: x = M·u + (b + b₀) + G·f + offset + n_k + (R/f)·k·ε_R, the
    terms in this order (the summation order of the NumPy models before the kernel)."""
    matrix, g_matrix, bias = state.matrix, state.g_matrix, state.bias
    turn_on_bias, ramp_sign, ramp_step = state.turn_on_bias, state.ramp_sign, state.ramp_step
    rate_noise, tick = state.rate_noise, state.tick[row]
    has_noise = not noise_silent(rate_noise)
    # & of the two tests, not ``and``: no branch between array reads, where numba would
    # count references if a counted caller compiles this
    g_term = (g_matrix.size > 0) & (force.size > 0)
    for c in range(3):
        if matrix.size:
            v = 0.0
            for j in range(3):
                v += true[j] * matrix[c, j]
        else:
            v = true[c]
        v = v + (bias[c] + turn_on_bias[row, c])
        if g_term:
            s = 0.0
            for j in range(3):
                s += force[j] * g_matrix[c, j]
            v += s
        if offset.size:
            v += offset[c]
        if has_noise:
            v += noise_value(rate_noise, row, c)
        if ramp_step > 0:
            v += ramp_step * tick * ramp_sign[row, c]
        out[c] = v


@kernel(counted=False)
def _output_sample(state: InertialSensorState, row: int, fresh: bool, x: np.ndarray) -> None:
    """Step 3 on ``x`` (in place): at an output tick (k mod D = D − 1, or a fresh row's
    first) y = limit(x + (e_k − e_{k−D})·f_o), held until the next; e_k is taken every
    tick (the angle history keeps e_{k−D} at slot k mod D)."""
    d, held, history, angle_noise = (
        state.decimation,
        state.held,
        state.angle_history,
        state.angle_noise,
    )
    tick = state.tick[row]
    sample = d == 1 or fresh or tick % d == d - 1
    quantized = not noise_silent(angle_noise)
    slot = tick % d
    for c in range(3):
        v = x[c]
        if quantized:
            new = noise_value(angle_noise, row, c)
            old = history[row, slot, c]
            history[row, slot, c] = new
            v = v + (new - old) * state.output_rate
        if sample:
            held[row, c] = _limit(v, state.full_scale, state.lsb, state.code)
        x[c] = held[row, c]


@kernel(counted=False)
def _delay(state: InertialSensorState, row: int, fresh: bool, x: np.ndarray) -> None:
    """Step 4 on ``x`` (in place): y_{k−L} out of the line of L = delay·f ticks (slot k mod
    L), x in; a fresh row's line is filled with its first sample."""
    line = state.delay_line
    length = line.shape[1]
    if length == 0:
        return
    slot = state.tick[row] % length
    for c in range(3):
        if fresh:
            for k in range(length):
                line[row, k, c] = x[c]
        v = line[row, slot, c]
        line[row, slot, c] = x[c]
        x[c] = v


@kernel(counted=False)
def sensor_row(
    state: InertialSensorState,
    row: int,
    true: np.ndarray,
    force: np.ndarray,
    offset: np.ndarray,
    out: np.ndarray,
) -> int:
    """One input tick of sensor ``row`` (the steps of :mod:`gimbal_sim.sensors.models`; the module
    docstring for the arguments and statuses: the error terms (:func:`_error_terms`), the filter
    (:func:`filter_row`, its state set to ``zi_unit``·x on a fresh row), the output
    sample and hold (:func:`_output_sample`), the delay (:func:`_delay`)."""
    rate_noise, angle_noise = state.rate_noise, state.angle_noise
    if not noise_ready(rate_noise, row):
        return HAND_OVER
    if not noise_ready(angle_noise, row):
        return HAND_OVER
    fresh = state.fresh[row]
    _error_terms(state, row, true, force, offset, out)
    b, zi, zi_unit = state.b, state.zi, state.zi_unit
    if b.size:
        if fresh:
            for c in range(3):
                for k in range(zi_unit.size):
                    zi[row, k, c] = zi_unit[k] * out[c]
        filter_row(b, state.a, zi, row, out)
    _output_sample(state, row, fresh, out)
    _delay(state, row, fresh, out)
    noise_advance(rate_noise, row)
    noise_advance(angle_noise, row)
    state.tick[row] += 1
    state.fresh[row] = False
    return OK


@kernel(counted=False)
def sensor_rows(
    state: InertialSensorState,
    true: np.ndarray,
    force: np.ndarray,
    offset: np.ndarray,
    out: np.ndarray,
) -> int:
    """:func:`sensor_row` for every row of ``true`` (B, n, 3) and each of its n ticks;
    ``force`` (B, n, 3) or (B, n, 0), ``offset`` (B, 3) or (B, 0), ``out`` (B, n, 3)."""
    for row in range(true.shape[0]):
        for t in range(true.shape[1]):
            status = sensor_row(state, row, true[row, t], force[row, t], offset[row], out[row, t])
            if status != OK:
                return status
    return OK
