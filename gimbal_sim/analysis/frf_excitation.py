"""What a frequency-response measurement (:mod:`gimbal_sim.analysis.frf`) injects: its
settings (:class:`FrfSpec`), the periodic excitation designed from them
(:func:`design_excitation`; the injection points, methods and estimators are described
in :mod:`~gimbal_sim.analysis.frf`) and the stage wrappers that add it to a running loop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from gimbal_sim.signals import AXES, CARRIER_CHANNELS, Estimate, Measurement
from gimbal_sim.validation import (
    SpecError,
    require_choice,
    require_int,
    require_positive,
    require_range,
)

INJECTIONS = (
    "torque",
    "controller",
    "command",
    "noise",
    *(f"carrier.{c}" for c in CARRIER_CHANNELS),
)
OUTPUTS = ("rate", "measured_rate", "estimated_rate", "controller")
DEFAULT_OUTPUT = {"torque": "rate", "controller": "controller"}
"""The output of an injection when none is given (``rate`` for the others)."""

METHODS = {"sine": 0.1, "multisine": 0.1, "chirp": 0.3, "prbs": 0.3}
"""Each method's stated tolerance (dB, and ×10 in degrees) against the linear plant on an
ideal, friction-free loop over its band (what ``tests/analysis/test_frf.py`` checks)."""

ESTIMATORS = ("h1", "h2")
DEFAULT_AMPLITUDE = {"torque": 0.2, "controller": 0.2, "command": 0.05, "noise": 0.01}
"""Peak excitation by injection: N·m, or rad/s (a carrier channel: 0.05 rad/s or m/s).
The torque is a fifth of the shipped motors' limit and ten times their bearings' Coulomb
friction (0.03, 0.02 N·m), so the joints slide: at 0.02 N·m the shipped elevation bearing
sticks and the measured open loop loses its crossover."""


@dataclass(frozen=True)
class FrfSpec:
    """What to measure and how.

    Attributes
    ----------
    axis : {"azimuth", "elevation"}
    injection : str
        One of :data:`INJECTIONS`.
    output : str or None
        One of :data:`OUTPUTS`; None takes the injection's default (module docstring).
    method : {"sine", "multisine", "chirp", "prbs"}
    min_frequency_hz, max_frequency_hz : float
        The band (Hz), 0 < f_min < f_max < Nyquist (checked against the loop's rate).
    resolution_hz : float or None
        Bin spacing 1/(N T) (Hz); f_min by default. PRBS rounds N up to 2ⁿ − 1.
    points : int
        Stepped-sine frequencies, log-spaced over the band (snapped to bins; duplicates
        merge), one gimbal each.
    amplitude : float or None
        Peak excitation (N·m or rad/s); :data:`DEFAULT_AMPLITUDE` by default.
    periods : int
        Whole periods analysed (≥ 2, so that the coherence means something).
    settle : float
        Seconds run before the analysed periods (rounded up to whole periods).
    realizations : int
        Gimbals of one batch with independent excitations (random multisine phases,
        shifted PRBS), averaged; the stepped sine uses one gimbal per frequency instead.
    phases : {"schroeder", "random"}
        Multisine phases.
    estimator : {"h1", "h2"}
    keep_carrier : bool
        Keep the scenario's carrier motion (a disturbance during the measurement); by
        default the carrier is still, so the FRF is the loop's alone. A carrier injection
        always replaces it.
    """

    axis: str = "elevation"
    injection: str = "controller"
    output: str | None = None
    method: str = "sine"
    min_frequency_hz: float = 1.0
    max_frequency_hz: float = 300.0
    resolution_hz: float | None = None
    points: int = 20
    amplitude: float | None = None
    periods: int = 3
    settle: float = 0.5
    realizations: int = 1
    phases: str = "schroeder"
    estimator: str = "h1"
    keep_carrier: bool = False

    def __post_init__(self) -> None:
        require_choice("axis", self.axis, AXES)
        require_choice("injection", self.injection, INJECTIONS)
        if self.output is not None:
            require_choice("output", self.output, OUTPUTS)
        require_choice("method", self.method, tuple(METHODS))
        require_choice("estimator", self.estimator, ESTIMATORS)
        require_choice("phases", self.phases, ("schroeder", "random"))
        require_positive("min_frequency_hz", self.min_frequency_hz)
        require_positive("max_frequency_hz", self.max_frequency_hz)
        if self.min_frequency_hz >= self.max_frequency_hz:
            raise SpecError(
                f"min_frequency_hz = {self.min_frequency_hz!r} ≥ max_frequency_hz = "
                f"{self.max_frequency_hz!r}; allowed: min < max"
            )
        if self.resolution_hz is not None:
            require_range(
                "resolution_hz", self.resolution_hz, 0.0, self.min_frequency_hz, low_open=True
            )
        if self.amplitude is not None:
            require_positive("amplitude", self.amplitude)
        require_int("points", self.points, 1, 1000)
        require_int("periods", self.periods, 2, 10_000)
        require_int("realizations", self.realizations, 1, 10_000)
        require_range("settle", self.settle, 0.0, 1e4)
        if self.injection.startswith("carrier.") and self.method not in ("sine", "multisine"):
            raise SpecError(
                f"method = {self.method!r} with injection = {self.injection!r}: a carrier "
                "excitation needs smooth position, rate and acceleration; allowed: 'sine', "
                "'multisine'"
            )
        if self.output == "controller" and self.injection not in ("torque", "controller"):
            raise SpecError(
                f"output = 'controller' with injection = {self.injection!r}: −U_c/U is the "
                "open loop of an injection at the plant input; allowed with 'torque', "
                "'controller'"
            )

    @property
    def response_output(self) -> str:
        """The output actually measured (the default filled in)."""
        return self.output or DEFAULT_OUTPUT.get(self.injection, "rate")

    @property
    def peak(self) -> float:
        """The excitation's peak (N·m or rad/s)."""
        return self.amplitude or DEFAULT_AMPLITUDE.get(self.injection, 0.05)


@dataclass(frozen=True)
class Excitation:
    """A periodic excitation of B gimbals.

    Sinusoidal ones (sine, multisine) keep their lines, ``frequency`` (B, M) Hz,
    ``amplitude`` (B, M) and ``phase`` (B, M) rad, so that a carrier profile can
    evaluate them (and their derivatives) at any time; every excitation keeps one
    period of tick samples, ``period`` (B, N).
    """

    period: np.ndarray
    dt: float
    bins: np.ndarray
    """The analysed bin of each gimbal (sine, (B,)) or the analysed bins (others, (F,))."""
    frequency: np.ndarray | None = None
    amplitude: np.ndarray | None = None
    phase: np.ndarray | None = None

    @property
    def length(self) -> int:
        return self.period.shape[1]

    def at(self, tick: int) -> np.ndarray:
        """d at tick ``tick`` for every gimbal, (B,)."""
        return self.period[:, tick % self.length]

    def derivatives(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∫d, d, ḋ at ``time`` (B,) s: position, rate, acceleration of a carrier channel
        whose rate is d = Σ a cos(2πft + φ)."""
        w = 2 * np.pi * self.frequency
        arg = w * np.asarray(time)[:, None] + self.phase
        return (
            np.sum(self.amplitude / w * np.sin(arg), axis=1),
            np.sum(self.amplitude * np.cos(arg), axis=1),
            np.sum(-self.amplitude * w * np.sin(arg), axis=1),
        )


def design_excitation(spec: FrfSpec, dt: float, rng: np.random.Generator) -> Excitation:
    """The excitation of ``spec`` at control period ``dt`` (s), Nyquist checked."""
    nyquist = 0.5 / dt
    if spec.max_frequency_hz >= nyquist:
        raise SpecError(
            f"max_frequency_hz = {spec.max_frequency_hz!r} is at or above the loop's Nyquist "
            f"frequency {nyquist:g} Hz; allowed: (min_frequency_hz, {nyquist:g})"
        )
    resolution = spec.resolution_hz or spec.min_frequency_hz
    length = round(1.0 / (resolution * dt))
    if spec.method == "prbs":
        bits = max(2, math.ceil(math.log2(length + 1)))
        length = 2**bits - 1
    require_int("period ticks (1 / (resolution_hz · dt))", length, 4, 10**7)
    step = 1.0 / (length * dt)
    k = np.arange(length)
    low, high = (
        math.ceil(spec.min_frequency_hz / step - 1e-9),
        math.floor(spec.max_frequency_hz / step + 1e-9),
    )
    band = np.arange(max(low, 1), high + 1)
    if band.size == 0:
        raise SpecError(
            f"no bin of spacing {step:g} Hz lies in [{spec.min_frequency_hz}, "
            f"{spec.max_frequency_hz}] Hz; lower resolution_hz"
        )
    if spec.method == "sine":
        wanted = np.geomspace(spec.min_frequency_hz, spec.max_frequency_hz, spec.points)
        bins = np.unique(np.clip(np.round(wanted / step).astype(int), band[0], band[-1]))
        lines = bins[:, None].astype(float)
        amplitude = np.full(lines.shape, spec.peak)
        phase = np.zeros(lines.shape)
        return _sinusoids(bins, lines * step, amplitude, phase, k, dt, spec.peak)
    batch = spec.realizations
    if spec.method == "multisine":
        count = band.size
        if spec.phases == "schroeder":
            m = np.arange(1, count + 1)
            phase = np.broadcast_to(-np.pi * m * (m - 1) / count, (batch, count))
        else:
            phase = rng.uniform(-np.pi, np.pi, (batch, count))
        frequency = np.broadcast_to(band * step, (batch, count))
        return _sinusoids(band, frequency, np.ones((batch, count)), phase, k, dt, spec.peak)
    if spec.method == "chirp":
        t = k * dt
        span = length * dt / math.log(spec.max_frequency_hz / spec.min_frequency_hz)
        one = np.cos(2 * np.pi * spec.min_frequency_hz * span * np.expm1(t / span))
        period = np.broadcast_to(spec.peak * one, (batch, length)).copy()
        return Excitation(period, dt, band)
    sequence = 2.0 * signal.max_len_seq(bits)[0] - 1.0
    shifts = rng.integers(0, length, batch)
    period = spec.peak * np.stack([np.roll(sequence, s) for s in shifts])
    return Excitation(period, dt, band)


def _sinusoids(
    bins: np.ndarray,
    frequency: np.ndarray,
    amplitude: np.ndarray,
    phase: np.ndarray,
    k: np.ndarray,
    dt: float,
    peak: float,
) -> Excitation:
    """Σ a cos(2πf t_k + φ) over one period, scaled so its peak is ``peak``."""
    arg = 2 * np.pi * frequency[:, :, None] * (k * dt) + phase[:, :, None]
    period = np.einsum("bm,bmk->bk", amplitude, np.cos(arg))
    scale = peak / np.abs(period).max(axis=1, keepdims=True)
    return Excitation(period * scale, dt, bins, frequency, amplitude * scale, phase)


class InjectingController:
    """The loop's controller with the excitation added at its output: u = u_c + d.

    Keeps u_c (``own``) and u (``applied``) of the last step, (B, 2) N·m.
    """

    def __init__(self, inner: Any, excitation: Excitation | None, axis: int) -> None:
        self.inner, self.excitation, self.axis = inner, excitation, axis
        self.tick = 0

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None:
        self.inner.reset(batch, dt, indices)

    def step(self, command: np.ndarray, estimate: Estimate, measurement: Measurement):
        self.own = np.asarray(self.inner.step(command, estimate, measurement), dtype=float)
        self.applied = self.own.copy()
        if self.excitation is not None:
            self.applied[:, self.axis] += self.excitation.at(self.tick)
        return self.applied


class InjectingSensors:
    """The loop's sensors with the excitation added to one axis's gyro (rad/s)."""

    def __init__(self, inner: Any, excitation: Excitation, component: int) -> None:
        self.inner, self.excitation, self.component = inner, excitation, component
        self.tick = 0

    def reset(self, batch: int, rng: np.random.Generator, indices=None) -> None:
        self.inner.reset(batch, rng, indices)

    def step(self, truth: Any) -> Measurement:
        measured = self.inner.step(truth)
        gyro = measured.gyro.copy()
        gyro[:, self.component] += self.excitation.at(self.tick)
        return dataclasses.replace(measured, gyro=gyro)


class ExcitationCarrier:
    """A carrier profile whose ``channel`` turns (or moves) at the excitation's rate."""

    def __init__(self, excitation: Excitation, channel: int) -> None:
        self.excitation, self.channel = excitation, channel

    def reset(self, batch: int, rng: np.random.Generator, indices=None) -> None:
        """Deterministic: nothing to draw."""

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = [np.zeros((np.size(time), len(CARRIER_CHANNELS))) for _ in range(3)]
        for array, values in zip(out, self.excitation.derivatives(time), strict=True):
            array[:, self.channel] = values
        return out[0], out[1], out[2]
