"""Deterministic waveforms: constant, sine, multi-sine, square, bumps and chirp.

Each spec sits next to its encoding for the profile's kernel (its row kernel
is in :mod:`gimbal_sim.profiles.kernels`); all values are in the channel's SI
unit (m, rad or rad/s), times in s, frequencies in Hz, phases in rad.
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
from gimbal_sim.profiles.kernels import BUMPS, CHIRP, CONSTANT, SINES, SQUARE
from gimbal_sim.profiles.sinusoids import sine_weights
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
        return Component(CONSTANT, (self.offset,))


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
        return fixed_sines((self.amplitude,), (self.frequency_hz,), (self.phase,))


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
        return fixed_sines(self.amplitudes, self.frequencies_hz, phases)


def fixed_sines(
    amplitudes: tuple[float, ...], frequencies_hz: tuple[float, ...], phases: tuple[float, ...]
) -> Component:
    """The same deterministic sum of sines on every channel (amplitudes, Hz, rad)."""
    omega = 2 * np.pi * np.array(frequencies_hz, dtype=float)
    weights = sine_weights(
        np.array(amplitudes, dtype=float).reshape(1, 1, -1),
        omega,
        np.array(phases, dtype=float).reshape(1, 1, -1),
    )
    return Component(SINES, omega=omega, fixed_weights=weights)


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
        return Component(SQUARE, (self.amplitude, self.frequency_hz, self.rise_time, self.phase))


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
        # the kernel's period 0 marks listed start times
        head = (self.amplitude, self.duration, self.period or 0.0, self.start)
        return Component(BUMPS, (*head, *(self.times or ())))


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
        logarithmic = float(self.method == "logarithmic")
        return Component(
            CHIRP,
            (
                self.amplitude,
                self.start_frequency_hz,
                self.end_frequency_hz,
                self.duration,
                logarithmic,
                self.phase,
            ),
        )
