"""Units at the edges: the unit names that appear in TOML keys and CLI flags, and their SI factors.

Inside the code every value is SI (rad, rad/s, m/s², N·m, s). A datasheet or
a TOML file may give a value in another unit; the unit is then spelled in the
key, as a suffix after the quantity's name (``amplitude_deg``,
``arw_deg_per_sqrt_h``, ``psd_g2_per_hz``). This module is the one table of
those unit names: each maps to the factor that turns a value in that unit
into SI, and to the label a plot prints.

=============================  ==============  =================================
unit name (key suffix)         label           factor to SI
=============================  ==============  =================================
``deg``                        °               π/180 → rad
``deg_per_s``, ``dps``         °/s             π/180 → rad/s
``deg_per_h``                  °/h             π/180/3600 → rad/s
``deg_per_sqrt_h``             °/√h            π/180/60 → rad/√s
``deg_per_h_per_sqrt_h``       °/h/√h          π/180/3600/60 → rad/s/√s
``deg_per_h2``                 °/h²            π/180/3600² → rad/s²
``deg_per_s2``                 °/s²            π/180 → rad/s²
``g``, ``mg``, ``ug``          g, mg, µg       9.80665·(1, 1e-3, 1e-6) → m/s²
=============================  ==============  =================================

and more below (:data:`UNITS`). :func:`factor` looks a name up, refusing an
unknown one with the list of known names; :func:`parse_unit` also accepts the
slash spelling a user types on a command line (``deg/s``, ``m/s^2``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gimbal_sim.validation import SpecError

STANDARD_GRAVITY = 9.80665
"""m/s², standard gravity (the value in the shipped model's ``<option gravity>``)."""

DEG = math.pi / 180.0
"""One degree in radians."""

HOUR = 3600.0
"""One hour in seconds."""

MILLI_G = 1e-3 * STANDARD_GRAVITY
MICRO_G = 1e-6 * STANDARD_GRAVITY


@dataclass(frozen=True)
class Unit:
    """A unit a value may be given in: its SI factor and its printed label."""

    factor: float
    label: str
    si: str
    """The SI unit the factor converts to."""


UNITS: dict[str, Unit] = {
    # SI itself, so a key may spell its unit even when it is SI
    "rad": Unit(1.0, "rad", "rad"),
    "rad_per_s": Unit(1.0, "rad/s", "rad/s"),
    "rad_per_s2": Unit(1.0, "rad/s²", "rad/s²"),
    "m": Unit(1.0, "m", "m"),
    "m_per_s": Unit(1.0, "m/s", "m/s"),
    "m_per_s2": Unit(1.0, "m/s²", "m/s²"),
    "s": Unit(1.0, "s", "s"),
    "hz": Unit(1.0, "Hz", "Hz"),
    # length
    "mm": Unit(1e-3, "mm", "m"),
    # torque, inertia and inductance (motor and bearing datasheets)
    "mnm": Unit(1e-3, "mN·m", "N·m"),
    "g_cm2": Unit(1e-7, "g·cm²", "kg·m²"),
    "mh": Unit(1e-3, "mH", "H"),
    # time
    "ms": Unit(1e-3, "ms", "s"),
    "h": Unit(HOUR, "h", "s"),
    # angle and its rates
    "deg": Unit(DEG, "°", "rad"),
    "arcsec": Unit(DEG / 3600.0, "″", "rad"),
    "deg_per_s": Unit(DEG, "°/s", "rad/s"),
    "dps": Unit(DEG, "°/s", "rad/s"),
    "deg_per_h": Unit(DEG / HOUR, "°/h", "rad/s"),
    "deg_per_s2": Unit(DEG, "°/s²", "rad/s²"),
    "deg_per_sqrt_h": Unit(DEG / 60.0, "°/√h", "rad/√s"),
    "dps_per_sqrt_hz": Unit(DEG, "°/s/√Hz", "rad/s/√Hz"),
    "deg_per_h_per_sqrt_h": Unit(DEG / HOUR / 60.0, "°/h/√h", "rad/s/√s"),
    "deg_per_h2": Unit(DEG / HOUR**2, "°/h²", "rad/s²"),
    "dps_per_g": Unit(DEG / STANDARD_GRAVITY, "°/s/g", "rad/s/(m/s²)"),
    # specific force and its integrals
    "g": Unit(STANDARD_GRAVITY, "g", "m/s²"),
    "mg": Unit(MILLI_G, "mg", "m/s²"),
    "ug": Unit(MICRO_G, "µg", "m/s²"),
    "ug_per_sqrt_hz": Unit(MICRO_G, "µg/√Hz", "m/s²/√Hz"),
    "m_per_s_per_sqrt_h": Unit(1.0 / 60.0, "m/s/√h", "m/s/√s"),
    "m_per_s_per_h_per_sqrt_h": Unit(1.0 / HOUR / 60.0, "m/s/h/√h", "m/s²/√s"),
    "m_per_s_per_h2": Unit(1.0 / HOUR**2, "m/s/h²", "m/s³"),
    # variances and spectral densities
    "dps2": Unit(DEG**2, "(°/s)²", "(rad/s)²"),
    "deg2_per_s4": Unit(DEG**2, "(°/s²)²", "(rad/s²)²"),
    "m2_per_s4": Unit(1.0, "(m/s²)²", "(m/s²)²"),
    "g2_per_hz": Unit(STANDARD_GRAVITY**2, "g²/Hz", "(m/s²)²/Hz"),
    "rad2_per_s2_per_hz": Unit(1.0, "(rad/s)²/Hz", "(rad/s)²/Hz"),
    "deg2_per_s2_per_hz": Unit(DEG**2, "(°/s)²/Hz", "(rad/s)²/Hz"),
    # ratios
    "percent": Unit(1e-2, "%", "1"),
    "ppm": Unit(1e-6, "ppm", "1"),
}
"""Every unit name a key may end in, with its factor to SI and its label."""

_SLASH_SPELLINGS = {
    "rad/s": "rad_per_s",
    "deg/s": "deg_per_s",
    "deg/h": "deg_per_h",
    "m/s^2": "m_per_s2",
    "m/s2": "m_per_s2",
    "m/s²": "m_per_s2",
    "°/s": "deg_per_s",
    "°/h": "deg_per_h",
}


def factor(unit: str) -> float:
    """The factor that turns a value in ``unit`` (a name of :data:`UNITS`) into SI."""
    try:
        return UNITS[unit].factor
    except KeyError:
        raise SpecError(
            f"unit {unit!r} is not known; allowed: {', '.join(sorted(UNITS))}"
        ) from None


def label(unit: str) -> str:
    """The printed label of ``unit`` (``"deg_per_h"`` → ``"°/h"``)."""
    factor(unit)
    return UNITS[unit].label


def parse_unit(text: str, allowed: tuple[str, ...] | None = None, key: str = "unit") -> str:
    """The unit name of ``text``, a name of :data:`UNITS` or a slash spelling (``deg/s``).

    With ``allowed``, only those unit names are accepted (e.g. the rate units
    of a gyro log); the error names ``key``, the value and what is allowed.
    """
    name = _SLASH_SPELLINGS.get(text, text)
    options = tuple(UNITS) if allowed is None else allowed
    if name not in options:
        spelled = [s for s, n in _SLASH_SPELLINGS.items() if n in options]
        raise SpecError(
            f"{key} = {text!r} is not recognised; allowed: {', '.join([*options, *spelled])}"
        )
    return name
