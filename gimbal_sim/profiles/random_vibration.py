"""Band-limited random vibration shaped by a PSD table, as a sum of random-phase sinusoids."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gimbal_sim.profiles.base import (
    PSD_DERIVATIVE_ORDER,
    ChannelComponentSpec,
    Component,
    FieldUnits,
    KindUnits,
)
from gimbal_sim.profiles.kernels import SINES
from gimbal_sim.profiles.sinusoids import sine_weights
from gimbal_sim.validation import SpecError, require_choice, require_int

PSD_UNITS: KindUnits = {
    # A bare `psd` is refused at the edge: a g²/Hz table typed under it would
    # silently be 96 times too small.
    "length": ("g2_per_hz",),
    "angle": ("rad2_per_s2_per_hz", "deg2_per_s2_per_hz"),
    "rate": ("rad2_per_s2_per_hz", "deg2_per_s2_per_hz"),
}
"""Keys of a PSD table: g²/Hz of acceleration, or (rad/s)²/Hz or (deg/s)²/Hz of a rate."""

MAX_TONES = 10_000
"""Most sinusoids one component may have: each costs a sine and a cosine per tick and
batch element, and 10⁴ already resolves a 1–1000 Hz band to 0.07 % per tone."""


@dataclass(frozen=True, kw_only=True)
class RandomVibrationSpec(ChannelComponentSpec):
    """Band-limited random vibration shaped by a PSD table, as a sum of sinusoids.

    The one-sided PSD S(f) is interpolated log-log between the table points
    and is zero outside them. It describes the acceleration on length
    channels ((m/s²)²/Hz), the angular rate on angle channels ((rad/s)²/Hz)
    and the commanded rate itself on rate channels ((rad/s)²/Hz): the
    quantity q = p⁽ᵈ⁾ with d = :data:`PSD_DERIVATIVE_ORDER` of the kind.

    The band [f_first, f_last] is cut into ``tones`` log-spaced sub-bands
    [eₖ, eₖ₊₁]; each contributes one tone at fₖ = √(eₖ eₖ₊₁) carrying the
    band's exact power Pₖ = ∫ S df (integrated analytically over the power
    laws). For each channel and batch element,

    .. math::

        q(t) = \\sum_k c_k \\sin(\\omega_k t + \\varphi_k),\\qquad
        p(t) = \\sum_k \\frac{c_k}{\\omega_k^d} \\sin(\\omega_k t + \\varphi_k),

    with ωₖ = 2π fₖ (the sign of p's terms is absorbed by the uniform random
    phases), and v, a its analytic derivatives. The phases φₖ ~ U[0, 2π) are
    drawn at reset, independently per batch element and channel. The
    amplitudes are

    - ``"fixed"`` (default): cₖ = √(2Pₖ), a random-phase multisine whose
      realised spectrum is the table in every realisation;
    - ``"rayleigh"``: cₖ = √(2Pₖ)·Rₖ, Rₖ Rayleigh with E[Rₖ²] = 1, which makes
      q a Gaussian process (the table is then its expected spectrum).

    Its rms position (and, on angle channels, its rms angular rate) must lie
    within the bounds of :mod:`gimbal_sim.limits`.

    Cost: each evaluation computes a sine and a cosine per tone, channel and
    batch element.

    Attributes
    ----------
    frequency_hz : tuple of float
        Table frequencies (Hz), > 0, strictly increasing, at least two.
    psd : tuple of float
        Table values, > 0, in SI ((m/s²)²/Hz or (rad/s)²/Hz); TOML takes
        them in the units of :data:`PSD_UNITS` (``psd_g2_per_hz``, ...).
    tones : int
        Number of sinusoids, 1 … :data:`MAX_TONES`.
    amplitude_distribution : str
        ``"fixed"`` or ``"rayleigh"``.
    """

    frequency_hz: tuple[float, ...]
    psd: tuple[float, ...]
    tones: int = 200
    amplitude_distribution: str = "fixed"
    type: ClassVar[str] = "random_vibration"
    unit_keys: ClassVar[FieldUnits] = {"psd": PSD_UNITS}

    def __post_init__(self) -> None:
        super().__post_init__()
        frequency = self._set_floats("frequency_hz")
        psd = self._set_floats("psd")
        if len(frequency) < 2 or len(psd) != len(frequency):
            raise SpecError(
                f"frequency_hz has {len(frequency)} and psd {len(psd)} entries; "
                "they must be equally long, with at least two points"
            )
        if frequency[0] <= 0 or np.any(np.diff(frequency) <= 0):
            raise SpecError(
                f"frequency_hz = {frequency!r} must be positive and strictly increasing"
            )
        if np.any(np.asarray(psd) <= 0):
            raise SpecError(
                f"psd = {psd!r} has a value ≤ 0; allowed: > 0 (log-log interpolation; "
                "the PSD is zero outside the table anyway)"
            )
        object.__setattr__(self, "tones", require_int("tones", self.tones, 1, MAX_TONES))
        require_choice(
            "amplitude_distribution", self.amplitude_distribution, ("fixed", "rayleigh")
        )
        # the physical bound holds for the rms (a random peak has no hard bound)
        tones = _RandomVibration(self)
        rms = math.sqrt(np.sum(tones.base_amplitude**2) / 2)
        rms_rate = math.sqrt(np.sum((tones.base_amplitude * tones.omega) ** 2) / 2)
        self._check_motion("psd", rms, rms_rate)

    def build(self) -> Component:
        return _RandomVibration(self)


def _psd_integral(f: np.ndarray, table_f: np.ndarray, table_s: np.ndarray) -> np.ndarray:
    """∫ S df from table_f[0] to f (f within the table) for the log-log interpolated table.

    On segment i, S = sᵢ (f/fᵢ)ⁿ with n = ln(sᵢ₊₁/sᵢ)/ln(fᵢ₊₁/fᵢ), whose
    integral from fᵢ is sᵢ fᵢ ((f/fᵢ)ⁿ⁺¹ − 1)/(n + 1), or sᵢ fᵢ ln(f/fᵢ) for n = −1.
    """
    exponent = np.diff(np.log(table_s)) / np.diff(np.log(table_f))

    def partial(x: np.ndarray, seg: np.ndarray) -> np.ndarray:
        n1 = exponent[seg] + 1
        ratio = x / table_f[seg]
        flat = np.abs(n1) < 1e-12
        safe_n1 = np.where(flat, 1.0, n1)
        power_law = (ratio**safe_n1 - 1) / safe_n1
        return table_s[seg] * table_f[seg] * np.where(flat, np.log(ratio), power_law)

    segments = np.arange(len(exponent))
    at_points = np.concatenate([[0.0], np.cumsum(partial(table_f[1:], segments))])
    seg = np.clip(np.searchsorted(table_f, f, side="right") - 1, 0, len(exponent) - 1)
    return at_points[seg] + partial(f, seg)


class _RandomVibration(Component):
    """Sine weights drawn per gimbal at reset: uniform phases, fixed or Rayleigh amplitudes."""

    def __init__(self, spec: RandomVibrationSpec) -> None:
        table_f, table_s = np.array(spec.frequency_hz), np.array(spec.psd)
        edges = np.geomspace(table_f[0], table_f[-1], spec.tones + 1)
        power = np.diff(_psd_integral(edges, table_f, table_s))
        super().__init__(SINES, omega=2 * np.pi * np.sqrt(edges[:-1] * edges[1:]))
        order = PSD_DERIVATIVE_ORDER[spec.kind]
        self.base_amplitude = np.sqrt(2 * power) / self.omega**order
        self._rayleigh = spec.amplitude_distribution == "rayleigh"
        self._shape = (len(spec.channels), spec.tones)

    @property
    def weight_size(self) -> int:
        return 6 * self._shape[0] * self._shape[1]

    def weights(self, count: int, rng: np.random.Generator) -> np.ndarray:
        # All phases, then all amplitudes, each element after element: a
        # partial reset of one element draws what a batch of one does.
        phase = rng.uniform(0.0, 2 * np.pi, size=(count, *self._shape))
        amplitude = np.broadcast_to(self.base_amplitude, phase.shape)
        if self._rayleigh:
            amplitude = amplitude * rng.rayleigh(scale=math.sqrt(0.5), size=phase.shape)
        return sine_weights(amplitude, self.omega, phase).reshape(count, -1)
