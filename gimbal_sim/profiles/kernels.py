"""The profiles' per-tick math: one compiled kernel per waveform, and the profile's sum.

Every component of a :class:`~gimbal_sim.profiles.base.Profile`, whatever its
type, is encoded in one common form (a *tagged table*), so that a profile of
any mix of components is one value of one numba type, :class:`ProfileState`,
and one compiled :func:`profile_row` evaluates all of them (no specialisation
per mix of components, no ``literal_unroll``). Component c of the table has

- ``kind[c]``, its tag (:data:`SINES`, :data:`CONSTANT`, :data:`SQUARE`,
  :data:`BUMPS`, :data:`CHIRP`, :data:`SPLINE`);
- its profile columns ``channels[channel_start[c]:channel_start[c + 1]]``;
- its scalar parameters ``params[param_start[c]:param_start[c + 1]]``
  (per tag, listed at each row function);
- its tones ``omega[tone_start[c]:tone_start[c + 1]]`` (rad/s, sine sums);
- its sine weights ``weights[row, weight_start[c]:weight_start[c + 1]]``, one
  row per gimbal: the (2K, 3n_w) matrix W of
  :func:`~gimbal_sim.profiles.sinusoids.sine_weights`, row-major, n_w = 1
  (the same value on every channel) or the component's n channels. The
  weights are the only part a reset changes (random phases and amplitudes).

Row kernels (each adds its p, v, a at time t (s) to row ``row`` of the outputs
``position``, ``velocity``, ``acceleration`` (B, C) at the channels of
component ``c``, in the channels' SI units; each reads its parameters from
``state`` by index, creating no views, so a call costs no reference counting):

- ``sine_sum_add(state, c, row, t, position, velocity, acceleration)``:
  p = Σₖ [sin ωₖt, cos ωₖt] · W (a fixed sine, multi-sine, random vibration);
- ``constant_add(...)``: params (offset,);
- ``square_add(...)``: params (A, f, τ, φ), :class:`~gimbal_sim.profiles.SquareSpec`;
- ``bumps_add(...)``: params (A, w, period, start, times...), period 0 for
  listed times, :class:`~gimbal_sim.profiles.BumpsSpec`;
- ``chirp_add(...)``: params (A, f₀, f₁, T, logarithmic, φ),
  :class:`~gimbal_sim.profiles.ChirpSpec`;
- ``spline_add(...)``: params (N, n, x₀…x_{N−1}, c (4, N−1, n) row-major,
  last sample (n,)), a piecewise cubic p = ((c₀ s + c₁) s + c₂) s + c₃,
  s = t − xᵢ, held outside [x₀, x_{N−1}] (:class:`~gimbal_sim.profiles.CsvReplaySpec`).

They are inlined into :func:`profile_row`, which is inlined into the kernels
that call it, and read the table element by element: a view of a state's
array made per call, or a raising path, makes numba count references per
call, which measured 0.3–1.5 µs a row where the row now costs 20–50 ns.

The profile (the stage's contract, :mod:`gimbal_sim.kernels`):

- ``profile_row(state, row, t, position, velocity, acceleration) -> status``:
  p, v, a of gimbal ``row`` at time ``t`` into row ``row`` of the outputs
  (B, C), overwritten: the sum of its components in order; always
  :data:`~gimbal_sim.kernels.OK`.
- ``profile_rows(state, time, position, velocity, acceleration) -> status``:
  :func:`profile_row` for every row and time of ``time`` (B, T) into outputs
  (T, B, C).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gimbal_sim.kernels import OK, kernel

SINES, CONSTANT, SQUARE, BUMPS, CHIRP, SPLINE = range(6)
"""Component tags of :class:`ProfileState` (module docstring)."""


class ProfileState(NamedTuple):
    """A profile's components as one tagged table (module docstring); int64 and float64
    arrays, C-contiguous, so that every profile has the same numba type."""

    kind: np.ndarray
    channel_start: np.ndarray
    channels: np.ndarray
    param_start: np.ndarray
    params: np.ndarray
    tone_start: np.ndarray
    omega: np.ndarray
    weight_start: np.ndarray
    weights: np.ndarray
    """(B, Σ weights), the live sine weights (a reset draws into them)."""


@kernel(inline=True)
def _add(state, c, row, p, v, a, position, velocity, acceleration):
    """Add one value p, v, a to every channel of component ``c`` in ``row``."""
    for k in range(state.channel_start[c], state.channel_start[c + 1]):
        out = state.channels[k]
        position[row, out] += p
        velocity[row, out] += v
        acceleration[row, out] += a


@kernel(inline=True)
def sine_sum_add(state, c, row, t, position, velocity, acceleration):
    """p, v, a = [sin ωₖt, cos ωₖt]ₖ · W added, tone by tone (W as in the module docstring).

    One sine and one cosine per tone, whatever the number of channels.
    """
    first, tones = state.tone_start[c], state.tone_start[c + 1] - state.tone_start[c]
    if tones == 0:
        return
    start, n = state.channel_start[c], state.channel_start[c + 1] - state.channel_start[c]
    base = state.weight_start[c]
    columns = (state.weight_start[c + 1] - base) // (6 * tones)
    width = 3 * columns
    for k in range(tones):
        s = math.sin(t * state.omega[first + k])
        co = math.cos(t * state.omega[first + k])
        sin_row = base + k * width
        cos_row = base + (tones + k) * width
        # no local name for the weights: it would be reference-counted per tone
        for ch in range(n):
            sin_col = sin_row + (ch if columns > 1 else 0)
            cos_col = cos_row + (ch if columns > 1 else 0)
            out = state.channels[start + ch]
            for kind in range(3):
                term = s * state.weights[row, sin_col] + co * state.weights[row, cos_col]
                if kind == 0:
                    position[row, out] += term
                elif kind == 1:
                    velocity[row, out] += term
                else:
                    acceleration[row, out] += term
                sin_col += columns
                cos_col += columns


@kernel(inline=True)
def constant_add(state, c, row, t, position, velocity, acceleration):
    """p = offset, v = a = 0; params (offset,)."""
    offset = state.params[state.param_start[c]]
    _add(state, c, row, offset, 0.0, 0.0, position, velocity, acceleration)


@kernel(inline=True)
def square_add(state, c, row, t, position, velocity, acceleration):
    """The square wave with half-sine edges of :class:`~gimbal_sim.profiles.SquareSpec`;
    params (A, f, τ, φ).

    P = 1/f; the time in the cycle u = (t + φ/(2πf)) mod P, the time from the
    nearest edge s = ((u + P/4) mod P/2) − P/4 (rising edges at 0, falling at
    P/2), polarity +1 for u in [0, P/4) ∪ [3P/4, P); on an edge (|s| < τ/2)
    p = ±A sin(πs/τ), v = ±A (π/τ) cos(πs/τ), a = ∓A (π/τ)² sin(πs/τ); on the
    flats p = ±A sign(s), v = a = 0 (τ = 0: the ideal square, p = ±A·(s ≥ 0 ? 1 : −1)).
    """
    at = state.param_start[c]
    amplitude, frequency = state.params[at], state.params[at + 1]
    tau, phase = state.params[at + 2], state.params[at + 3]
    period = 1.0 / frequency
    in_cycle = (t + phase / (2 * math.pi * frequency)) % period
    s = (in_cycle + period / 4) % (period / 2) - period / 4
    polarity = 1.0 if (in_cycle < period / 4 or in_cycle >= 3 * period / 4) else -1.0
    slope = curve = 0.0
    if tau == 0:
        shape = 1.0 if s >= 0 else -1.0
    elif abs(s) < tau / 2:
        x = math.pi * s / tau
        shape = math.sin(x)
        slope = math.pi / tau * math.cos(x)
        curve = -((math.pi / tau) ** 2) * shape
    else:
        shape = 0.0 if s == 0 else math.copysign(1.0, s)
    scale = amplitude * polarity
    _add(
        state,
        c,
        row,
        scale * shape,
        scale * slope,
        scale * curve,
        position,
        velocity,
        acceleration,
    )


@kernel(inline=True)
def bumps_add(state, c, row, t, position, velocity, acceleration):
    """Haversine bumps of :class:`~gimbal_sim.profiles.BumpsSpec`; params (A, w, period,
    start, times...), period 0 for listed times.

    s, the time since the latest bump start (start + k·period, or the last
    listed time ≤ t); within a bump (0 ≤ s < w), with k = 2π/w:
    p = A/2 (1 − cos ks), v = A/2 k sin ks, a = A/2 k² cos ks; 0 elsewhere.
    """
    at = state.param_start[c]
    amplitude, duration = state.params[at], state.params[at + 1]
    period, start = state.params[at + 2], state.params[at + 3]
    since = -1.0
    if period > 0:
        if t >= start:
            since = (t - start) % period
    else:
        # the last listed start at or before t (bisect_right − 1)
        low, high = at + 4, state.param_start[c + 1]
        while low < high:
            middle = (low + high) // 2
            if state.params[middle] <= t:
                low = middle + 1
            else:
                high = middle
        if low > at + 4:
            since = t - state.params[low - 1]
    if not 0 <= since < duration:
        return
    k = 2 * math.pi / duration
    half = amplitude / 2
    x = k * since
    cos = math.cos(x)
    p, v, a = half * (1 - cos), half * k * math.sin(x), half * k**2 * cos
    _add(state, c, row, p, v, a, position, velocity, acceleration)


@kernel(inline=True)
def chirp_add(state, c, row, t, position, velocity, acceleration):
    """The swept sine of :class:`~gimbal_sim.profiles.ChirpSpec`; params (A, f₀, f₁, T,
    logarithmic, φ): p = A sin(θ + φ), v = A θ' cos(θ + φ),
    a = A (θ'' cos(θ + φ) − θ'² sin(θ + φ)); after T the frequency stays f₁
    (θ'' = 0) and θ runs on at 2π f₁."""
    at = state.param_start[c]
    amplitude, f0, f1 = state.params[at], state.params[at + 1], state.params[at + 2]
    duration, logarithmic = state.params[at + 3], state.params[at + 4] != 0
    within = min(t, duration)
    if not logarithmic or f0 == f1:
        rate = (f1 - f0) / duration
        theta = 2 * math.pi * (f0 * within + rate * within**2 / 2)
        frequency, sweep_rate = f0 + rate * within, rate
    else:
        log_ratio = math.log(f1 / f0)
        growth = math.exp(log_ratio * within / duration)
        theta = 2 * math.pi * f0 * duration * (growth - 1) / log_ratio
        frequency, sweep_rate = f0 * growth, f0 * growth * log_ratio / duration
    theta += 2 * math.pi * f1 * (t - within)
    if t > duration:
        sweep_rate = 0.0
    angle = theta + state.params[at + 5]
    sin, cos = math.sin(angle), math.cos(angle)
    d_theta, dd_theta = 2 * math.pi * frequency, 2 * math.pi * sweep_rate
    p = amplitude * sin
    v = amplitude * d_theta * cos
    a = amplitude * (dd_theta * cos - d_theta**2 * sin)
    _add(state, c, row, p, v, a, position, velocity, acceleration)


@kernel(inline=True)
def spline_add(state, c, row, t, position, velocity, acceleration):
    """A piecewise cubic through recorded samples (module docstring): inside
    [x₀, x_{N−1}) its value and derivatives, at or after x_{N−1} the last sample
    with v = a = 0, before x₀ the first value with v = a = 0."""
    at = state.param_start[c]
    points, n = int(state.params[at]), int(state.params[at + 1])
    x = at + 2  # where the times start
    end = state.params[x + points - 1]
    segments = points - 1
    coefficients = x + points
    last = coefficients + 4 * segments * n
    inside = 0 <= t < end
    clipped = min(max(t, 0.0), end)
    # the segment holding the clipped time (bisect_right − 1, kept within the table)
    low, high = 0, points
    while low < high:
        middle = (low + high) // 2
        if state.params[x + middle] <= clipped:
            low = middle + 1
        else:
            high = middle
    i = min(max(low - 1, 0), segments - 1)
    s = clipped - state.params[x + i]
    start = state.channel_start[c]
    for ch in range(n):
        c0 = state.params[coefficients + (0 * segments + i) * n + ch]
        c1 = state.params[coefficients + (1 * segments + i) * n + ch]
        c2 = state.params[coefficients + (2 * segments + i) * n + ch]
        c3 = state.params[coefficients + (3 * segments + i) * n + ch]
        out = state.channels[start + ch]
        if t >= end:
            position[row, out] += state.params[last + ch]
        else:
            position[row, out] += ((c0 * s + c1) * s + c2) * s + c3
        if inside:
            velocity[row, out] += (3 * c0 * s + 2 * c1) * s + c2
            acceleration[row, out] += 6 * c0 * s + 2 * c1


@kernel(inline=True)
def profile_row(state, row, t, position, velocity, acceleration):
    """p, v, a of ``row`` at ``t`` (s) into row ``row`` of the outputs (B, C), overwritten:
    its components' sum in order."""
    for out in range(position.shape[1]):
        position[row, out] = 0.0
        velocity[row, out] = 0.0
        acceleration[row, out] = 0.0
    for c in range(state.kind.size):
        kind = state.kind[c]
        if kind == SINES:
            sine_sum_add(state, c, row, t, position, velocity, acceleration)
        elif kind == CONSTANT:
            constant_add(state, c, row, t, position, velocity, acceleration)
        elif kind == SQUARE:
            square_add(state, c, row, t, position, velocity, acceleration)
        elif kind == BUMPS:
            bumps_add(state, c, row, t, position, velocity, acceleration)
        elif kind == CHIRP:
            chirp_add(state, c, row, t, position, velocity, acceleration)
        else:
            spline_add(state, c, row, t, position, velocity, acceleration)
    return OK


@kernel(allocates=False)
def profile_rows(state, time, position, velocity, acceleration):
    """:func:`profile_row` of every row i and time j of ``time`` (B, T) into [j, i] of
    the outputs (T, B, C)."""
    for j in range(time.shape[1]):
        p, v, a = position[j], velocity[j], acceleration[j]
        for i in range(time.shape[0]):
            profile_row(state, i, time[i, j], p, v, a)
    return OK
