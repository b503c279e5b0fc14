"""Deterministic waveforms: constant, sine, multi-sine, square, bumps and chirp.

Each spec sits next to its evaluator; all values are in the channel's SI unit
(m, rad or rad/s), times in s, frequencies in Hz, phases in rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gimbal_sim.profiles.base import (
    PHASE_UNITS,
    VALUE_UNITS,
    ChannelComponentSpec,
    Component,
    FieldUnits,
)
from gimbal_sim.profiles.sinusoids import sine_sum, sine_weights
from gimbal_sim.stages import Triple
from gimbal_sim.validation import SpecError, require_choice, require_nonnegative, require_positive


@dataclass(frozen=True, kw_only=True)
class ConstantSpec(ChannelComponentSpec):
    """A constant offset: p = offset, v = a = 0 (offset in the channel's SI unit)."""

    offset: float
    type: ClassVar[str] = "constant"
    unit_keys: ClassVar[FieldUnits] = {"offset": VALUE_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        self._check_motion("offset", abs(self._set_float("offset")))

    def build(self) -> Component:
        return _Constant(self.offset)


class _Constant(Component):
    def __init__(self, offset: float) -> None:
        self._offset = offset

    def evaluate(self, t: np.ndarray) -> Triple:
        zero = np.zeros((*t.shape, 1))
        return zero + self._offset, zero, zero


@dataclass(frozen=True, kw_only=True)
class SineSpec(ChannelComponentSpec):
    """p = A·sin(2π f t + φ).

    Attributes
    ----------
    amplitude : float
        A ≥ 0, in the channel's SI unit.
    frequency_hz : float
        f > 0 (Hz).
    phase : float
        φ (rad).
    """

    amplitude: float
    frequency_hz: float
    phase: float = 0.0
    type: ClassVar[str] = "sine"
    unit_keys: ClassVar[FieldUnits] = {"amplitude": VALUE_UNITS, "phase": PHASE_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        amplitude = self._set_float("amplitude")
        require_nonnegative("amplitude", amplitude)
        # f = 0 would be a constant sin φ: that is what `constant` is for
        require_positive("frequency_hz", self._set_float("frequency_hz"))
        self._check_motion("amplitude", amplitude, amplitude * 2 * math.pi * self.frequency_hz)
        self._set_float("phase")

    def build(self) -> Component:
        return _FixedSines((self.amplitude,), (self.frequency_hz,), (self.phase,))


@dataclass(frozen=True, kw_only=True)
class MultiSineSpec(ChannelComponentSpec):
    """p = Σₖ Aₖ·sin(2π fₖ t + φₖ); equally long lists (empty ``phases``: all 0)."""

    amplitudes: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    phases: tuple[float, ...] = ()
    type: ClassVar[str] = "multisine"
    unit_keys: ClassVar[FieldUnits] = {"amplitudes": VALUE_UNITS, "phases": PHASE_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        amplitudes = self._set_floats("amplitudes")
        frequencies = self._set_floats("frequencies_hz")
        phases = self._set_floats("phases")
        require_nonnegative("amplitudes", amplitudes)
        require_positive("frequencies_hz", frequencies)
        if not amplitudes or len(frequencies) != len(amplitudes):
            raise SpecError(
                f"amplitudes has {len(amplitudes)} and frequencies_hz {len(frequencies)} "
                "entries; they must be equally long and not empty"
            )
        if phases and len(phases) != len(amplitudes):
            raise SpecError(
                f"phases has {len(phases)} entries; allowed: none (all 0) or "
                f"{len(amplitudes)}, one per amplitude"
            )
        peak_rate = sum(a * 2 * math.pi * f for a, f in zip(amplitudes, frequencies, strict=True))
        self._check_motion("amplitudes", sum(amplitudes), peak_rate)

    def build(self) -> Component:
        phases = self.phases or (0.0,) * len(self.amplitudes)
        return _FixedSines(self.amplitudes, self.frequencies_hz, phases)


class _FixedSines(Component):
    """The same deterministic sum of sines on every channel (amplitudes, Hz, rad)."""

    def __init__(
        self,
        amplitudes: tuple[float, ...],
        frequencies_hz: tuple[float, ...],
        phases: tuple[float, ...],
    ) -> None:
        self._omega = 2 * np.pi * np.array(frequencies_hz, dtype=float)
        self._weights = sine_weights(
            np.array(amplitudes, dtype=float).reshape(1, 1, -1),
            self._omega,
            np.array(phases, dtype=float).reshape(1, 1, -1),
        )

    def evaluate(self, t: np.ndarray) -> Triple:
        return sine_sum(t, self._weights, self._omega)


@dataclass(frozen=True, kw_only=True)
class SquareSpec(ChannelComponentSpec):
    """A square wave of period 1/f whose edges are half sines of duration ``rise_time``.

    With period P = 1/f and τ = ``rise_time``, the ideal wave is +A while
    sin(2π f t + φ) ≥ 0 and −A otherwise. Around each edge (time s from its
    centre, |s| < τ/2) the position follows ±A·sin(π s/τ), so

    .. math::

        v = \\pm A\\frac{\\pi}{\\tau}\\cos\\frac{\\pi s}{\\tau},\\qquad
        a = \\mp A\\frac{\\pi^2}{\\tau^2}\\sin\\frac{\\pi s}{\\tau}

    and v = a = 0 on the flats: position and velocity are continuous, the
    acceleration is finite (it jumps by A π²/τ² at the ends of an edge).

    ``rise_time = 0`` is the ideal square, allowed on rate channels only (the
    rate command of the paper's step test): its derivative is impulsive, and
    v = a = 0 is reported, i.e. the regular part. A carrier position needs
    finite velocity, so on length and angle channels ``rise_time > 0``.

    Attributes
    ----------
    amplitude : float
        A ≥ 0, in the channel's SI unit.
    frequency_hz : float
        f > 0 (Hz).
    rise_time : float
        τ (s), 0 ≤ τ ≤ P/2.
    phase : float
        φ (rad).
    """

    amplitude: float
    frequency_hz: float
    rise_time: float = 0.0
    phase: float = 0.0
    type: ClassVar[str] = "square"
    unit_keys: ClassVar[FieldUnits] = {"amplitude": VALUE_UNITS, "phase": PHASE_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        require_nonnegative("amplitude", self._set_float("amplitude"))
        frequency = self._set_float("frequency_hz")
        require_positive("frequency_hz", frequency)
        rise_time = self._set_float("rise_time")
        if not 0 <= rise_time <= 0.5 / frequency:
            raise SpecError(
                f"rise_time = {rise_time!r} is outside the allowed range "
                f"[0, {0.5 / frequency}] s (half the period)"
            )
        if rise_time == 0 and self.kind != "rate":
            raise SpecError(
                f"rise_time = 0 (an ideal square) on {self.kind} channel(s) "
                f"{list(self.channels)} would need an impulsive velocity; "
                "allowed: rise_time > 0, or rise_time = 0 on rate channels"
            )
        # an ideal edge (rate channels only) has no rate of its own to bound
        edge_rate = self.amplitude * math.pi / rise_time if rise_time > 0 else 0.0
        self._check_motion("amplitude", self.amplitude, edge_rate)
        self._set_float("phase")

    def build(self) -> Component:
        return _Square(self)


class _Square(Component):
    def __init__(self, spec: SquareSpec) -> None:
        self._spec = spec

    def evaluate(self, t: np.ndarray) -> Triple:
        spec = self._spec
        period = 1.0 / spec.frequency_hz
        in_cycle = np.mod(t + spec.phase / (2 * np.pi * spec.frequency_hz), period)
        # s: time from the nearest edge; rising edges at 0 (and P), falling at P/2
        s = np.mod(in_cycle + period / 4, period / 2) - period / 4
        polarity = np.where((in_cycle < period / 4) | (in_cycle >= 3 * period / 4), 1.0, -1.0)
        tau = spec.rise_time
        if tau == 0:
            shape, slope, curve = np.where(s >= 0, 1.0, -1.0), np.zeros_like(s), np.zeros_like(s)
        else:
            on_edge = np.abs(s) < tau / 2
            x = np.pi * s / tau
            shape = np.where(on_edge, np.sin(x), np.sign(s))
            slope = np.where(on_edge, np.pi / tau * np.cos(x), 0.0)
            curve = np.where(on_edge, -((np.pi / tau) ** 2) * np.sin(x), 0.0)
        scale = spec.amplitude * polarity
        return (scale * shape)[..., None], (scale * slope)[..., None], (scale * curve)[..., None]


@dataclass(frozen=True, kw_only=True)
class BumpsSpec(ChannelComponentSpec):
    """Haversine displacement bumps of peak A and duration w.

    Each bump, started at time t₀ (s = t − t₀ ∈ [0, w)), is

    .. math::

        p = \\frac{A}{2}\\Bigl(1 - \\cos\\frac{2\\pi s}{w}\\Bigr),\\quad
        v = \\frac{A}{2}\\frac{2\\pi}{w}\\sin\\frac{2\\pi s}{w},\\quad
        a = \\frac{A}{2}\\Bigl(\\frac{2\\pi}{w}\\Bigr)^2\\cos\\frac{2\\pi s}{w},

    and zero outside: the shape is in displacement, so the position stays in
    [0, A] however many bumps come, the velocity is continuous and the
    acceleration finite (peak 2π²A/w², jumping at the ends of a bump).

    Bumps start at ``start + k·period`` (k = 0, 1, ...) or at the listed
    ``times``; they never overlap.

    Attributes
    ----------
    amplitude : float
        A ≥ 0, in the channel's SI unit.
    duration : float
        w > 0 (s).
    period : float or None
        Repetition period (s), ≥ w. Exactly one of ``period`` and ``times``.
    start : float
        Time of the first periodic bump (s), ≥ 0.
    times : tuple of float or None
        Start times (s), increasing, each ≥ 0 and ≥ w after the previous one.
    """

    amplitude: float
    duration: float
    period: float | None = None
    start: float = 0.0
    times: tuple[float, ...] | None = None
    type: ClassVar[str] = "bumps"
    unit_keys: ClassVar[FieldUnits] = {"amplitude": VALUE_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        amplitude = self._set_float("amplitude")
        require_nonnegative("amplitude", amplitude)
        duration = self._set_float("duration")
        require_positive("duration", duration)
        self._check_motion("amplitude", amplitude, amplitude * math.pi / duration)
        require_nonnegative("start", self._set_float("start"))
        if (self.period is None) == (self.times is None):
            raise SpecError(
                f"period = {self.period!r}, times = {self.times!r}: give exactly one of them"
            )
        if self.period is not None:
            period = self._set_float("period")
            if period < duration:
                raise SpecError(
                    f"period = {period!r} is shorter than duration = {duration!r}; "
                    "allowed: period ≥ duration (bumps do not overlap)"
                )
            return
        if self.start != 0:
            raise SpecError(f"start = {self.start!r} applies to periodic bumps only")
        times = self._set_floats("times")
        if not times:
            raise SpecError("times = () is empty; give at least one start time")
        require_nonnegative("times", times)
        gaps = np.diff(times)
        if np.any(gaps < duration):
            i = int(np.argmax(gaps < duration))
            raise SpecError(
                f"times[{i + 1}] = {times[i + 1]!r} starts less than duration = {duration!r} "
                f"after times[{i}] = {times[i]!r}; allowed: increasing, ≥ duration apart"
            )

    def build(self) -> Component:
        return _Bumps(self)


class _Bumps(Component):
    def __init__(self, spec: BumpsSpec) -> None:
        self._spec = spec
        self._times = None if spec.times is None else np.array(spec.times)

    def evaluate(self, t: np.ndarray) -> Triple:
        spec = self._spec
        if self._times is None:
            since = np.where(t >= spec.start, np.mod(t - spec.start, spec.period), -1.0)
        else:
            last = np.searchsorted(self._times, t, side="right") - 1
            since = np.where(last >= 0, t - self._times[np.maximum(last, 0)], -1.0)
        active = (since >= 0) & (since < spec.duration)
        k = 2 * np.pi / spec.duration
        half = np.where(active, spec.amplitude / 2, 0.0)
        x = k * since
        return (
            (half * (1 - np.cos(x)))[..., None],
            (half * k * np.sin(x))[..., None],
            (half * k**2 * np.cos(x))[..., None],
        )


@dataclass(frozen=True, kw_only=True)
class ChirpSpec(ChannelComponentSpec):
    """Swept sine p = A·sin(θ(t) + φ) from f₀ to f₁ over ``duration`` T.

    The instantaneous frequency f(t) = θ'(t)/2π is

    - ``linear``: f(t) = f₀ + (f₁ − f₀) t/T, θ = 2π(f₀ t + (f₁ − f₀) t²/(2T));
    - ``logarithmic``: f(t) = f₀ rᵗᐟᵀ with r = f₁/f₀,
      θ = 2π f₀ T (rᵗᐟᵀ − 1)/ln r (both f > 0);

    as in :func:`scipy.signal.chirp` (which uses cos; here sin). After T the
    frequency stays f₁ and the phase runs on continuously. Derivatives:

    .. math::

        v = A\\,\\theta'\\cos(\\theta + \\varphi),\\qquad
        a = A\\,(\\theta''\\cos(\\theta + \\varphi) - \\theta'^2\\sin(\\theta + \\varphi)),

    θ' = 2π f(t), θ'' = 2π f'(t) (f' = (f₁ − f₀)/T, or f(t) ln r / T; 0 after T).

    Attributes
    ----------
    amplitude : float
        A ≥ 0, in the channel's SI unit.
    start_frequency_hz, end_frequency_hz : float
        f₀, f₁ (Hz), ≥ 0 (> 0 for ``logarithmic``).
    duration : float
        T > 0 (s).
    method : str
        ``"linear"`` or ``"logarithmic"``.
    phase : float
        φ (rad).
    """

    amplitude: float
    start_frequency_hz: float
    end_frequency_hz: float
    duration: float
    method: str = "linear"
    phase: float = 0.0
    type: ClassVar[str] = "chirp"
    unit_keys: ClassVar[FieldUnits] = {"amplitude": VALUE_UNITS, "phase": PHASE_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        require_nonnegative("amplitude", self._set_float("amplitude"))
        require_choice("method", self.method, ("linear", "logarithmic"))
        for key in ("start_frequency_hz", "end_frequency_hz"):
            value = self._set_float(key)
            if value < 0 or (value == 0 and self.method == "logarithmic"):
                allowed = "> 0 for a logarithmic sweep" if value == 0 else "≥ 0"
                raise SpecError(f"{key} = {value!r} is not allowed; allowed: {allowed}")
        require_positive("duration", self._set_float("duration"))
        top = max(self.start_frequency_hz, self.end_frequency_hz)
        self._check_motion("amplitude", self.amplitude, self.amplitude * 2 * math.pi * top)
        self._set_float("phase")

    def build(self) -> Component:
        return _Chirp(self)


class _Chirp(Component):
    def __init__(self, spec: ChirpSpec) -> None:
        self._spec = spec

    def _phase_and_frequency(self, t: np.ndarray) -> Triple:
        """θ(t), f(t), f'(t) for 0 ≤ t ≤ T (formulas in :class:`ChirpSpec`)."""
        spec = self._spec
        f0, f1, duration = spec.start_frequency_hz, spec.end_frequency_hz, spec.duration
        if spec.method == "linear" or f0 == f1:
            rate = (f1 - f0) / duration
            return 2 * np.pi * (f0 * t + rate * t**2 / 2), f0 + rate * t, np.full_like(t, rate)
        log_ratio = math.log(f1 / f0)
        growth = np.exp(log_ratio * t / duration)
        theta = 2 * np.pi * f0 * duration * (growth - 1) / log_ratio
        return theta, f0 * growth, f0 * growth * log_ratio / duration

    def evaluate(self, t: np.ndarray) -> Triple:
        spec = self._spec
        within = np.minimum(t, spec.duration)
        theta, frequency, sweep_rate = self._phase_and_frequency(within)
        after = t > spec.duration
        theta = theta + 2 * np.pi * spec.end_frequency_hz * (t - within)
        sweep_rate = np.where(after, 0.0, sweep_rate)
        angle = theta + spec.phase
        sin, cos = np.sin(angle), np.cos(angle)
        d_theta, dd_theta = 2 * np.pi * frequency, 2 * np.pi * sweep_rate
        a = spec.amplitude
        return (
            (a * sin)[..., None],
            (a * d_theta * cos)[..., None],
            (a * (dd_theta * cos - d_theta**2 * sin))[..., None],
        )
