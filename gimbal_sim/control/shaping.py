"""Torque-command shaping: a chain of second-order sections between the controller and the motor.

The sections a servo engineer puts in front of a structural mode, each an
analog prototype H(s) with ω₀ = 2π·``frequency_hz``, unity gain at DC:

``notch``
    (s² + 2ζ_z ω₀ s + ω₀²)/(s² + 2ζ_p ω₀ s + ω₀²) with ζ_p = ``width_hz``/(2·f₀)
    and ζ_z = ζ_p·10^(−``depth_db``/20): the gain at f₀ is −``depth_db``, and
    ``width_hz`` is the distance between the −3 dB points of a deep notch
    (exactly 2ζ_p f₀ for ζ_z = 0).
``lowpass``
    ω₀²/(s² + 2ζ ω₀ s + ω₀²), ζ = ``damping`` (1/√2 by default: Butterworth).
``leadlag``
    (s/ω_z + 1)/(s/ω_p + 1) with ω_z = ω₀/√α, ω_p = ω₀√α and
    α = (1 + sin φ)/(1 − sin φ), φ = ``phase_deg``: the phase peaks at f₀ with
    the value φ (> 0 a lead, < 0 a lag), the gain goes from 1 to α.

Each is discretized for the control period T by the bilinear transform
prewarped at ω₀, s = K (z − 1)/(z + 1) with K = ω₀/tan(ω₀T/2), so that the
discrete section has the analog one's response exactly at f₀ (the notch's
centre, the low-pass's corner, the lead's peak). A section needs
f₀ < 1/(2T) (below the Nyquist frequency of the control rate).

:class:`TorqueShaping` wraps any controller and filters its torque output
through the chain, per axis, batch-first (direct form II transposed, state
(B, 2, n, 2)). It acts after the controller's own saturation: the motor
clamps the shaped torque to its limit; the controller's anti-windup (and a
disturbance observer inside it) see the torque before shaping.

Kernels: the chain's own state is :class:`ShapingState`, its math
``shaping_filter_row(state, row, torque) -> None`` (the torque (2,) in N·m
filtered in place), which :meth:`TorqueShaping.step` runs whatever the inner
controller. Over a shipped inner controller, ``TorqueShaping.kernel_state()``
is a :class:`ShapingKernelState` (its own state and the inner's), whose
registered ``controller_row`` is
``shaping_row(state, row, command, rate, gyro, encoder, torque) -> status``
(the contract of :mod:`gimbal_sim.control.base`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from gimbal_sim.control.base import (
    ControllerBase,
    controller_reads_finite,
    controller_restart_row,
    controller_row,
    register_kernels,
)
from gimbal_sim.control.tuning import TunableWrapper
from gimbal_sim.kernels import OK, kernel
from gimbal_sim.signals import AXES, Estimate, Measurement
from gimbal_sim.stages import Controller
from gimbal_sim.tunable import Tunable
from gimbal_sim.validation import SpecError, per_axis, require_choice, spec_from_mapping

SECTION_TYPES = ("notch", "lowpass", "leadlag")
_KEYS = {
    "notch": ("width_hz", "depth_db"),
    "lowpass": ("damping",),
    "leadlag": ("phase_deg",),
}
"""The keys each section type uses besides ``type`` and ``frequency_hz``."""

_TUNED = {
    "notch": ("frequency_hz", "width_hz"),
    "lowpass": ("frequency_hz",),
    "leadlag": ("frequency_hz",),
}
"""A section's tunable parameters: its frequencies and widths."""

_TUNING_SPAN = {"frequency_hz": 2.0, "width_hz": 4.0}
"""A tunable is searched within a factor of this either side of its spec value."""

PerAxis = float | tuple[float, float]


@dataclass(frozen=True, kw_only=True)
class ShapingSection:
    """One second-order section (module docstring); values are scalars or pairs
    (azimuth, elevation).

    Attributes
    ----------
    type : str
        ``"notch"``, ``"lowpass"`` or ``"leadlag"``.
    frequency_hz : float or pair
        f₀ (Hz) > 0: the notch's centre, the low-pass's corner, the lead/lag's
        peak; below the control rate's Nyquist frequency (checked at reset).
    width_hz : float or pair
        Notch only: the −3 dB width (Hz) > 0.
    depth_db : float or pair
        Notch only: the attenuation at f₀ (dB) ≥ 0; 40 by default.
    damping : float or pair
        Low-pass only: ζ > 0; 1/√2 by default.
    phase_deg : float or pair
        Lead/lag only: the peak phase φ (°), 0 < |φ| < 90.
    """

    type: str
    frequency_hz: PerAxis
    width_hz: PerAxis | None = None
    depth_db: PerAxis | None = None
    damping: PerAxis | None = None
    phase_deg: PerAxis | None = None

    def __post_init__(self) -> None:
        require_choice("shaping type", self.type, SECTION_TYPES)
        defaults = {"depth_db": 40.0, "damping": 1.0 / math.sqrt(2.0)}
        for key in ("width_hz", "depth_db", "damping", "phase_deg"):
            value = getattr(self, key)
            if value is None:
                if key in _KEYS[self.type] and key not in defaults:
                    raise SpecError(f"shaping type = {self.type!r} needs {key}")
                if key in _KEYS[self.type]:
                    object.__setattr__(self, key, per_axis(key, defaults[key]))
                continue
            if key not in _KEYS[self.type]:
                raise SpecError(
                    f"{key} given for shaping type = {self.type!r}; it takes "
                    f"frequency_hz, {', '.join(_KEYS[self.type])}"
                )
            object.__setattr__(self, key, per_axis(key, value))
        object.__setattr__(self, "frequency_hz", per_axis("frequency_hz", self.frequency_hz))
        for key in ("frequency_hz", "width_hz", "damping"):
            value = getattr(self, key)
            if value is not None and min(value) <= 0:
                raise SpecError(
                    f"shaping {self.type} {key} = {list(value)} is not positive; allowed: > 0"
                )
        if self.depth_db is not None and min(self.depth_db) < 0:
            raise SpecError(f"shaping notch depth_db = {list(self.depth_db)}; allowed: ≥ 0 dB")
        if self.phase_deg is not None and not all(0 < abs(p) < 90 for p in self.phase_deg):
            raise SpecError(
                f"shaping leadlag phase_deg = {list(self.phase_deg)}; allowed: 0 < |φ| < 90"
            )

    def table(self) -> dict[str, Any]:
        """The section as a ``[[controller.shaping]]`` table."""
        return {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in asdict(self).items()
            if v is not None
        }


def shaping_sections(value: Any) -> tuple[ShapingSection, ...]:
    """The sections of a ``[[controller.shaping]]`` array (tables) or of specs."""
    if isinstance(value, Mapping) or not isinstance(value, Sequence) or isinstance(value, str):
        raise SpecError(
            f"shaping = {value!r} is not an array of tables ([[controller.shaping]] entries)"
        )
    out = []
    for i, entry in enumerate(value):
        if isinstance(entry, ShapingSection):
            out.append(entry)
        elif isinstance(entry, Mapping):
            out.append(spec_from_mapping(ShapingSection, dict(entry), f"shaping[{i}]"))
        else:
            raise SpecError(f"shaping[{i}] = {entry!r} is not a table")
    return tuple(out)


def analog_coefficients(
    kind: str,
    frequency: np.ndarray,
    width: np.ndarray | None = None,
    other: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Analog prototype (b, a), each (..., 3) in descending powers of s, of one section type.

    ``frequency`` f₀ (Hz); ``width`` the notch's width (Hz); ``other`` the
    notch's depth (dB), the low-pass's ζ or the lead/lag's φ (°) (module docstring).
    """
    w0 = 2.0 * np.pi * np.asarray(frequency, dtype=float)
    one, zero = np.ones_like(w0), np.zeros_like(w0)
    if kind == "notch":
        pole = np.asarray(width) / (2.0 * np.asarray(frequency))
        zero_damping = pole * 10.0 ** (-np.asarray(other) / 20.0)
        b = np.stack([one, 2 * zero_damping * w0, w0**2], -1)
        a = np.stack([one, 2 * pole * w0, w0**2], -1)
    elif kind == "lowpass":
        b = np.stack([zero, zero, w0**2], -1)
        a = np.stack([one, 2 * np.asarray(other) * w0, w0**2], -1)
    else:
        sine = np.sin(np.radians(other))
        alpha = np.sqrt((1 + sine) / (1 - sine))
        b = np.stack([zero, alpha / w0, one], -1)
        a = np.stack([zero, 1.0 / (alpha * w0), one], -1)
    return b, a


def prewarped_bilinear(
    b: np.ndarray, a: np.ndarray, frequency: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (b_z, a_z), each (..., 3) in powers z⁰, z⁻¹, z⁻², a_z[..., 0] = 1.

    s = K (z − 1)/(z + 1), K = ω₀/tan(ω₀T/2): for (b₀s² + b₁s + b₂) the
    numerator becomes (b₀K² + b₁K + b₂) + 2(b₂ − b₀K²) z⁻¹ + (b₀K² − b₁K + b₂) z⁻².
    A first-order section (b₀ = a₀ = 0) maps to (b₁K + b₂) + (b₂ − b₁K) z⁻¹ instead
    (the second-order form would carry a cancelled pole at z = −1).
    """
    w0 = 2.0 * np.pi * np.asarray(frequency, dtype=float)
    k = (w0 / np.tan(w0 * dt / 2.0))[..., None]
    first = ((b[..., 0] == 0) & (a[..., 0] == 0))[..., None]

    def transform(c: np.ndarray) -> np.ndarray:
        c0, c1, c2 = c[..., 0:1] * k**2, c[..., 1:2] * k, c[..., 2:3]
        second = np.concatenate([c0 + c1 + c2, 2 * (c2 - c0), c0 - c1 + c2], -1)
        return np.where(first, np.concatenate([c1 + c2, c2 - c1, 0 * c2], -1), second)

    bz, az = transform(b), transform(a)
    return bz / az[..., :1], az / az[..., :1]


def _spec_values(sections: Sequence[ShapingSection]) -> list[dict[str, np.ndarray]]:
    """Each section's parameters as arrays (2,): f₀ and the keys of its type."""
    return [
        {k: np.array(getattr(s, k)) for k in ("frequency_hz", *_KEYS[s.type])} for s in sections
    ]


def discretize(
    sections: Sequence[ShapingSection],
    values: Sequence[Mapping[str, np.ndarray]],
    batch: int,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(b, a), each (batch, 2, n, 3), of the n sections with parameter ``values`` (each (2,)
    or (batch, 2)) at period ``dt``; refuses a section whose f₀ is not below Nyquist."""
    nyquist = 0.5 / dt
    b = np.empty((batch, 2, len(sections), 3))
    a = np.empty_like(b)
    for i, (section, entry) in enumerate(zip(sections, values, strict=True)):
        frequency = np.broadcast_to(entry["frequency_hz"], (batch, 2))
        if not (frequency < nyquist).all():
            raise SpecError(
                f"shaping[{i}] {section.type} frequency_hz = {float(frequency.max()):g} is "
                f"not below the Nyquist frequency {nyquist:g} Hz of the control rate "
                f"{1 / dt:g} Hz; allowed: < {nyquist:g} Hz"
            )
        keys = _KEYS[section.type]
        width = entry.get("width_hz")
        other = entry[keys[-1]] if keys[-1] != "width_hz" else None
        analog = analog_coefficients(section.type, frequency, width, other)
        b[:, :, i], a[:, :, i] = prewarped_bilinear(*analog, frequency, dt)
    return b, a


def shaping_response(
    sections: Sequence[ShapingSection], frequency: np.ndarray, dt: float
) -> np.ndarray:
    """The chain's response (2, F) per axis at ``frequency`` (Hz), discretized at ``dt``:
    Π (b₀ + b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²), z = e^{j2πfT}. What
    :mod:`gimbal_sim.analysis.linear` multiplies the controller by."""
    b, a = discretize(sections, _spec_values(sections), 1, dt)
    z = np.exp(-2j * np.pi * np.asarray(frequency, dtype=float) * dt)
    powers = np.stack([np.ones_like(z), z, z**2])
    return np.prod((b[0] @ powers) / (a[0] @ powers), axis=1)


class ShapingState(NamedTuple):
    """A :class:`TorqueShaping`'s own live arrays after a reset."""

    b: np.ndarray
    """Numerators (B, 2, n, 3), powers z⁰, z⁻¹, z⁻²."""
    a: np.ndarray
    """Denominators (B, 2, n, 3), a₀ = 1."""
    state: np.ndarray
    """(s₁, s₂) of each section, (B, 2, n, 2)."""


@kernel
def shaping_filter_row(state: ShapingState, row: int, torque: np.ndarray) -> None:
    """Gimbal ``row``'s torque (2,) through the chain, in place (:class:`TorqueShaping`)."""
    b, a, s = state.b, state.a, state.state
    for axis in range(2):
        signal = torque[axis]
        for i in range(b.shape[2]):
            out = b[row, axis, i, 0] * signal + s[row, axis, i, 0]
            s[row, axis, i, 0] = (
                b[row, axis, i, 1] * signal - a[row, axis, i, 1] * out + s[row, axis, i, 1]
            )
            s[row, axis, i, 1] = b[row, axis, i, 2] * signal - a[row, axis, i, 2] * out
            signal = out
        torque[axis] = signal


@kernel(allocates=False)
def _filter_rows(state: ShapingState, torque: np.ndarray) -> None:
    for row in range(torque.shape[0]):
        shaping_filter_row(state, row, torque[row])


@kernel
def shaping_clear_row(state: ShapingState, row: int) -> None:
    """Gimbal ``row``'s chain at rest."""
    state.state[row] = 0.0


class ShapingKernelState(NamedTuple):
    """A :class:`TorqueShaping` over a shipped controller: its state and the inner's."""

    own: ShapingState
    inner: Any


@kernel
def shaping_reads_finite(
    state: ShapingKernelState,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
) -> bool:
    """What the inner controller reads (the chain reads only its output)."""
    return controller_reads_finite(state.inner, command, rate, gyro, encoder)


@kernel
def shaping_row(
    state: ShapingKernelState,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """``controller_row`` of a :class:`TorqueShaping` over a shipped controller."""
    status = controller_row(state.inner, row, command, rate, gyro, encoder, torque)
    if status == OK:
        shaping_filter_row(state.own, row, torque)
    return status


@kernel
def shaping_restart_row(state: ShapingKernelState, row: int) -> None:
    """Gimbal ``row`` from rest, the inner controller's too."""
    controller_restart_row(state.inner, row)
    shaping_clear_row(state.own, row)


register_kernels(ShapingKernelState, shaping_row, shaping_restart_row, shaping_reads_finite)


class TorqueShaping(TunableWrapper, ControllerBase):
    """A controller whose torque passes through a chain of second-order sections, batch-first.

    Per axis and section, with u the section's input and y its output
    (direct form II transposed, states s₁, s₂):

    .. math::

        y_k = b_0 u_k + s_{1,k},\\qquad
        s_{1,k+1} = b_1 u_k - a_1 y_k + s_{2,k},\\qquad
        s_{2,k+1} = b_2 u_k - a_2 y_k,

    the output of one section being the input of the next. A reset (full or
    of some gimbals) zeroes their states: the chain starts at rest.

    Parameters
    ----------
    inner : Controller
        The controller whose torque output is shaped.
    sections : sequence of ShapingSection
    """

    prefix = "shaping"

    def __init__(self, inner: Controller, sections: Sequence[ShapingSection]) -> None:
        self.inner = inner
        self.sections = shaping_sections(sections)
        if not self.sections:
            raise SpecError("shaping = []: give at least one section, or no shaping table")
        # per-section parameter arrays (2,), made (B, 2) by set_parameters
        self._values = _spec_values(self.sections)

    def _start(self, batch: int, dt: float) -> None:
        # a full reset keeps per-gimbal values of the same batch, as RateController.set_gains
        if any(np.ndim(v) == 2 and len(v) != batch for e in self._values for v in e.values()):
            self._values = _spec_values(self.sections)
        b, a = discretize(self.sections, self._values, batch, dt)
        self.inner.reset(batch, dt)
        self._own = ShapingState(b, a, np.zeros((batch, 2, len(self.sections), 2)))

    def _restart(self, rows: np.ndarray) -> None:
        self.inner.reset(self._batch, self._dt, indices=rows)
        for row in rows:
            shaping_clear_row(self._own, row)

    @property
    def shaping_state(self) -> ShapingState:
        """The chain's own live arrays (coefficients per gimbal, section states), after a
        reset: what its kernels read and write, whatever the inner controller is."""
        self._require_started()
        return self._own

    def kernel_state(self) -> ShapingKernelState | None:
        """Its own live arrays and the inner controller's kernel state, after a reset; None
        where the inner controller has none."""
        self._require_started()
        inner = getattr(self.inner, "kernel_state", lambda: None)()
        return None if inner is None else ShapingKernelState(self._own, inner)

    def response(self, frequency: np.ndarray, dt: float) -> np.ndarray:
        """:func:`shaping_response` of this chain's spec values, (2, F)."""
        return shaping_response(self.sections, frequency, dt)

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray:
        """The inner controller's torque (B, 2) in N·m, through the chain."""
        self._require_started()
        torque = np.array(self.inner.step(command, estimate, measurement), dtype=float)
        _filter_rows(self._own, torque)
        return torque

    # -- tuning: the wrapper's own part (gimbal_sim.control.tuning.TunableWrapper) --------
    def _own_space(self) -> dict[str, Tunable]:
        """``{i}_frequency_hz_{axis}`` of every section, ``{i}_width_hz_{axis}`` of a notch."""
        out = {}
        for i, section in enumerate(self.sections):
            for key in _TUNED[section.type]:
                span = _TUNING_SPAN[key]
                for axis, name in enumerate(AXES):
                    value = getattr(section, key)[axis]
                    out[f"{i}_{key}_{name}"] = Tunable(
                        value, value / span, value * span, True, "Hz"
                    )
        return out

    def _set_own(self, values: Mapping[str, np.ndarray]) -> None:
        for name, value in values.items():
            index, rest = name.split("_", 1)
            key, axis = rest.rsplit("_", 1)
            entry = self._values[int(index)]
            entry[key] = np.broadcast_to(entry[key], (self._batch, 2)).copy()
            entry[key][:, AXES.index(axis)] = value
        if values:
            b, a = discretize(self.sections, self._values, self._batch, self._dt)
            self._own.b[...], self._own.a[...] = b, a

    def _own_table(self, values: Mapping[str, float]) -> list[dict[str, Any]]:
        tables = [s.table() for s in self.sections]
        for name, value in values.items():
            index, rest = name.split("_", 1)
            key, axis = rest.rsplit("_", 1)
            tables[int(index)][key][AXES.index(axis)] = float(value)
        return tables
