"""Base-motion environments after published standards, as carrier profile components.

A ``standard_vibration`` component is a :class:`RandomVibrationSpec` (and, for
sine-on-random, a :class:`MultiSineSpec`) whose table comes from a named
environment (:data:`ENVIRONMENTS`):

=================  ==============================================================
environment        source, and what is the standard's and what is chosen
=================  ==============================================================
``truck``          MIL-STD-810H Method 514.8, Annex C, Category 4 (common carrier,
                   US highway truck), vertical axis: 0.015 g²/Hz from 10 to 40 Hz,
                   falling to 0.00015 g²/Hz at 500 Hz, 1.04 Grms — the standard's
                   tabulated breakpoints and Grms. (Its transverse and
                   longitudinal tables are not included.)
``helicopter``     Sine-on-random in the style of MIL-STD-810H Method 514.8,
                   Annex D, Category 14 (rotary-wing aircraft): a broadband random
                   floor with sinusoids at the main rotor's blade-pass frequency and
                   its harmonics. The numbers are chosen, not the standard's table:
                   a four-blade rotor at 4.3 Hz (blade pass 17.2 Hz, the UH-60's
                   258 rpm), peaks 0.5, 0.3, 0.2, 0.1 g at 1–4 × blade pass on a
                   flat 0.001 g²/Hz floor from 10 to 500 Hz.
``ship``           Roll of a ship in beam seas: the Pierson–Moskowitz wave spectrum
                   (ITTC two-parameter form, S_η(ω) = 5/16·H_s²·ω_p⁴·ω⁻⁵·
                   exp(−5/4·(ω_p/ω)⁴), ω_p = 0.40·√(g/H_s)) turned into wave slope
                   (deep water, k = ω²/g) and through a roll response
                   ω_n²/(ω_n² − ω² + 2jζω_nω). Chosen: H_s = 3.25 m (the middle of
                   WMO sea state 5, 2.5–4 m), a 10 s natural roll period, ζ = 0.1.
``road``           A vehicle on an ISO 8608 road: displacement PSD
                   G_d(n) = G_d(n₀)·(n/n₀)⁻² with n₀ = 0.1 cycle/m and the class's
                   geometric mean G_d(n₀) (class A 16·10⁻⁶ m³, ×4 per class to H),
                   at speed v (G_z(f) = G_d(f/v)/v), through a sprung mass's
                   transmissibility (1 + (2ζr)²)/((1 − r²)² + (2ζr)²), r = f/f_b.
                   Chosen: class C, 20 m/s, f_b = 1.2 Hz, ζ = 0.3, band 0.5–50 Hz.
=================  ==============================================================

The truck, helicopter and road environments specify a linear (vertical)
acceleration. On a length channel (``z``) the component applies it as
specified. On an angle channel it needs an assumption: the mount is rocked
about an axis at ``lever_arm`` r (m, the plain TOML key) from the point where the acceleration is
specified, so that the angular acceleration is a/r and the angular-rate PSD is
S_a(f)/(r·2πf)². ``lever_arm`` is a parameter (1 m by default: a vibration
of 1 g rocks the mount by 9.8 rad/s²). The ship environment is an angle
spectrum and takes angle channels only.

Analytic spectra (ship, road) are tabulated at :data:`TABLE_POINTS` log-spaced
frequencies and interpolated log-log between them (the component's rule);
:func:`environment_table` gives that table, :func:`analytic_psd` the formula.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from gimbal_sim.profiles.base import ChannelComponentSpec, Component
from gimbal_sim.profiles.periodic import MultiSineSpec
from gimbal_sim.profiles.random_vibration import RandomVibrationSpec
from gimbal_sim.validation import SpecError, require_choice, require_positive

G = 9.80665
"""Standard gravity (m/s²): the g of g²/Hz."""

TABLE_POINTS = 120
"""Points of the table of an analytic spectrum (log-spaced over its band)."""

ISO_8608_CLASSES = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
"""ISO 8608 road classes: the geometric mean G_d(n₀) (m³) of each class."""

ISO_8608_N0 = 0.1
"""ISO 8608 reference spatial frequency n₀ (cycle/m)."""


@dataclass(frozen=True)
class Environment:
    """One environment: its kind, band and (for sine-on-random) sinusoids.

    ``kind`` is ``"acceleration"`` (PSD in (m/s²)²/Hz of a vertical acceleration) or
    ``"angle"`` (PSD in rad²/Hz of an angle); ``sines`` are (frequency Hz, peak in the
    kind's unit: m/s², rad) pairs.
    """

    name: str
    kind: str
    band_hz: tuple[float, float]
    table_hz: tuple[float, ...] = ()
    table_psd: tuple[float, ...] = ()
    """Breakpoints (Hz, SI PSD) where the standard tabulates them; empty: analytic."""
    sines: tuple[tuple[float, float], ...] = ()
    grms: float | None = None
    """The standard's tabulated Grms (g), where it gives one."""


ENVIRONMENTS = {
    "truck": Environment(
        "truck",
        "acceleration",
        (10.0, 500.0),
        (10.0, 40.0, 500.0),
        tuple(v * G**2 for v in (0.015, 0.015, 0.00015)),
        grms=1.04,
    ),
    "helicopter": Environment(
        "helicopter",
        "acceleration",
        (10.0, 500.0),
        (10.0, 500.0),
        (0.001 * G**2, 0.001 * G**2),
        sines=tuple((17.2 * k, a * G) for k, a in ((1, 0.5), (2, 0.3), (3, 0.2), (4, 0.1))),
    ),
    "ship": Environment("ship", "angle", (0.03, 0.5)),
    "road": Environment("road", "acceleration", (0.5, 50.0)),
}


@dataclass(frozen=True)
class AnalyticParameters:
    """The chosen parameters of the analytic environments (module docstring)."""

    significant_wave_height: float = 3.25
    roll_period: float = 10.0
    roll_damping_ratio: float = 0.1
    road_class: str = "C"
    speed: float = 20.0
    body_frequency_hz: float = 1.2
    body_damping_ratio: float = 0.3


def analytic_psd(name: str, frequency_hz: np.ndarray, p: AnalyticParameters) -> np.ndarray:
    """The one-sided PSD per Hz of an analytic environment (ship: roll angle, rad²/Hz;
    road: vertical body acceleration, (m/s²)²/Hz) at ``frequency_hz``."""
    f = np.asarray(frequency_hz, dtype=float)
    w = 2 * np.pi * f
    if name == "ship":
        hs = p.significant_wave_height
        wp = 0.40 * math.sqrt(G / hs)
        wave = 5.0 / 16.0 * hs**2 * wp**4 * w**-5.0 * np.exp(-1.25 * (wp / w) ** 4)  # m²·s
        slope = (w**2 / G) ** 2 * wave
        wn = 2 * np.pi / p.roll_period
        roll = np.abs(wn**2 / (wn**2 - w**2 + 2j * p.roll_damping_ratio * wn * w)) ** 2
        return 2 * np.pi * roll * slope  # per rad/s → per Hz
    if name == "road":
        profile = ISO_8608_CLASSES[p.road_class] * (f / (ISO_8608_N0 * p.speed)) ** -2 / p.speed
        r, z = f / p.body_frequency_hz, p.body_damping_ratio
        transmitted = (1 + (2 * z * r) ** 2) / ((1 - r**2) ** 2 + (2 * z * r) ** 2)
        return w**4 * profile * transmitted
    raise SpecError(f"environment {name!r} is tabulated, not analytic")


def environment_table(
    name: str, parameters: AnalyticParameters | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The PSD table (Hz, SI) of an environment: the standard's breakpoints, or the
    analytic spectrum at :data:`TABLE_POINTS` log-spaced frequencies of its band."""
    env = ENVIRONMENTS[name]
    if env.table_hz:
        return np.array(env.table_hz), np.array(env.table_psd)
    f = np.geomspace(*env.band_hz, TABLE_POINTS)
    return f, analytic_psd(name, f, parameters or AnalyticParameters())


@dataclass(frozen=True, kw_only=True)
class StandardVibrationSpec(ChannelComponentSpec):
    """A standard environment (module docstring) on length or angle channels.

    Attributes
    ----------
    environment : str
        A name of :data:`ENVIRONMENTS`.
    lever_arm : float
        r (m), > 0: on angle channels a linear acceleration a becomes a/r (rad/s²).
    significant_wave_height, roll_period, roll_damping_ratio : float
        Ship (m, s, 1).
    road_class : str
        ISO 8608 class A–H.
    speed, body_frequency_hz, body_damping_ratio : float
        Road (m/s, Hz, 1).
    tones : int
        Sinusoids of the random part (:class:`RandomVibrationSpec`).
    """

    environment: str
    lever_arm: float = 1.0
    # flat for TOML; the chosen values are AnalyticParameters' (one place)
    significant_wave_height: float = AnalyticParameters.significant_wave_height
    roll_period: float = AnalyticParameters.roll_period
    roll_damping_ratio: float = AnalyticParameters.roll_damping_ratio
    road_class: str = AnalyticParameters.road_class
    speed: float = AnalyticParameters.speed
    body_frequency_hz: float = AnalyticParameters.body_frequency_hz
    body_damping_ratio: float = AnalyticParameters.body_damping_ratio
    tones: int = 200
    type: ClassVar[str] = "standard_vibration"

    def __post_init__(self) -> None:
        super().__post_init__()
        require_choice("environment", self.environment, ENVIRONMENTS)
        require_choice("road_class", self.road_class, ISO_8608_CLASSES)
        for key in (
            "lever_arm",
            "significant_wave_height",
            "roll_period",
            "roll_damping_ratio",
            "speed",
            "body_frequency_hz",
            "body_damping_ratio",
        ):
            require_positive(key, self._set_float(key))
        env = ENVIRONMENTS[self.environment]
        if env.kind == "angle" and self.kind != "angle":
            raise SpecError(
                f"environment = {self.environment!r} is an angle spectrum; channels = "
                f"{list(self.channels)} are {self.kind} channels; allowed: roll, pitch, yaw"
            )
        if self.kind == "rate":
            raise SpecError(
                f"channels = {list(self.channels)}: a base-motion environment is carrier "
                "motion; allowed: x, y, z, roll, pitch, yaw"
            )
        parts = self.parts()  # builds (and so checks) the random and sine parts
        object.__setattr__(self, "_parts", parts)

    @property
    def parameters(self) -> AnalyticParameters:
        return AnalyticParameters(
            **{f.name: getattr(self, f.name) for f in fields(AnalyticParameters)}
        )

    def rate_table(self) -> tuple[np.ndarray, np.ndarray]:
        """The table the random part draws from: acceleration PSD on length channels,
        angular-rate PSD ((rad/s)²/Hz) on angle channels (module docstring)."""
        env = ENVIRONMENTS[self.environment]
        f, psd = environment_table(self.environment, self.parameters)
        if self.kind == "length":
            return f, psd
        w = 2 * np.pi * f
        if env.kind == "angle":
            return f, psd * w**2
        return f, psd / (self.lever_arm * w) ** 2

    def parts(self) -> tuple[Any, ...]:
        """The :class:`RandomVibrationSpec` and, for sine-on-random, :class:`MultiSineSpec`."""
        f, psd = self.rate_table()
        random = RandomVibrationSpec(
            channels=self.channels, frequency_hz=tuple(f), psd=tuple(psd), tones=self.tones
        )
        sines = ENVIRONMENTS[self.environment].sines
        if not sines:
            return (random,)
        scale = 1.0 if self.kind == "length" else 1.0 / self.lever_arm
        # position amplitude of a sinusoidal acceleration of peak A: A/ω²
        amplitudes = tuple(a * scale / (2 * np.pi * fs) ** 2 for fs, a in sines)
        tones = MultiSineSpec(
            channels=self.channels,
            amplitudes=amplitudes,
            frequencies_hz=tuple(fs for fs, _ in sines),
        )
        return random, tones

    def build(self) -> Component:
        return _Sum([part.build() for part in self._parts])


class _Sum(Component):
    """Components added on the same channels; each draws from the Generator in turn."""

    def __init__(self, parts: list[Component]) -> None:
        super().__init__(-1)  # never encoded itself: the profile encodes its parts
        self._parts = tuple(parts)

    def parts(self) -> tuple[Component, ...]:
        return self._parts
