"""The shared base of every profile component, and :class:`Profile`, their sum over channels.

A component is a spec (a frozen dataclass of SI values, checked when built)
and an evaluator (:class:`Component`) that its :meth:`ComponentSpec.build`
returns. :meth:`ComponentSpec.from_mapping` reads a spec from a TOML table,
converting unit-suffixed keys through :mod:`gimbal_sim.units`; which spec a
table's ``type`` names is the registry's (:mod:`gimbal_sim.profiles.registry`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from gimbal_sim import units
from gimbal_sim.indexing import as_slice
from gimbal_sim.limits import AMPLITUDE_LIMITS, MAX_RATE
from gimbal_sim.stages import Triple
from gimbal_sim.units import DEG
from gimbal_sim.validation import (
    SpecError,
    as_float,
    require_batch,
    require_choice,
    require_finite_array,
    require_reset_indices,
    spec_from_mapping,
)

CHANNEL_KINDS: dict[str, str] = {
    "x": "length",
    "y": "length",
    "z": "length",
    "roll": "angle",
    "pitch": "angle",
    "yaw": "angle",
    "azimuth": "rate",
    "elevation": "rate",
}
"""Kind of every channel a profile may have (see :mod:`gimbal_sim.profiles`)."""

PSD_DERIVATIVE_ORDER: dict[str, int] = {"length": 2, "angle": 1, "rate": 0}
"""Which derivative of the position a random-vibration PSD describes, per channel kind."""

KindUnits = Mapping[str, tuple[str, ...]]
"""Channel kind → the units a value's key may name, as :data:`gimbal_sim.units.UNITS`
names; ``""`` is the plain key (``amplitude``), whose value is in SI."""

FieldUnits = Mapping[str, KindUnits]
"""Spec field → the units its key may name per channel kind (the fields that take units)."""

VALUE_UNITS: KindUnits = {"length": ("",), "angle": ("", "deg"), "rate": ("", "deg_per_s")}
"""Keys of a value in the channel's own unit (m, rad or rad/s): SI, or degrees."""

PHASE_UNITS: KindUnits = dict.fromkeys(CHANNEL_KINDS.values(), ("", "deg"))
"""Keys of a waveform phase on any channel: rad, or degrees."""


def _float_tuple(key: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
        raise SpecError(f"{key} = {value!r} is not a list of numbers")
    return tuple(as_float(f"{key}[{i}]", v) for i, v in enumerate(value))


def _channel_tuple(value: Any) -> tuple[str, ...]:
    if not isinstance(value, str | Sequence):
        raise SpecError(f"channels = {value!r} is not a channel name or a list of them")
    names = (value,) if isinstance(value, str) else tuple(value)
    if not names:
        raise SpecError("channels = () is empty; give at least one channel")
    for name in names:
        require_choice("channel", name, CHANNEL_KINDS)
    if len(set(names)) != len(names):
        raise SpecError(f"channels = {names!r} names a channel twice")
    kinds = {CHANNEL_KINDS[n] for n in names}
    if len(kinds) > 1:
        raise SpecError(
            f"channels = {names!r} mixes channel kinds {sorted(kinds)}; one component's "
            "values share one unit, so give each kind its own component"
        )
    return names


# ----------------------------------------------------------------- component base


class Component(ABC):
    """The evaluator of one component spec, built by :meth:`ComponentSpec.build`.

    This default is deterministic: ``reset`` has nothing to draw.
    """

    def reset(  # noqa: B027 (a deterministic component has nothing to draw)
        self, batch: int, rng: np.random.Generator, indices: np.ndarray | None
    ) -> None:
        """Draw a new realisation for all ``batch`` elements, or only ``indices``.

        A random component draws for a partial reset exactly what a reset of
        ``indices.size`` elements draws, so that one element restarted alone
        gets the realisation a batch of one would get from the same ``rng``.
        """

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> Triple:
        """Position, velocity and acceleration at times ``t``, shaped (B, *S) (s).

        Each is shaped (B, *S, n) in the channels' SI units, or (B, *S, 1)
        for the same value on each of the spec's n channels.
        """


class ComponentSpec(ABC):
    """Base of every component spec: its ``type`` name, its channels and its evaluator."""

    type: ClassVar[str]
    """The name that selects this spec in a TOML table's ``type`` key."""
    channels: tuple[str, ...]
    """The channels the component acts on."""

    @abstractmethod
    def build(self) -> Component:
        """A new evaluator of this spec."""

    @classmethod
    @abstractmethod
    def from_mapping(
        cls, items: Mapping[str, Any], context: str = "", base_dir: str | Path | None = None
    ) -> Self:
        """The spec from a TOML table or dict without its ``type`` key.

        ``context`` prefixes error messages; ``base_dir`` is the folder that
        relative file names are relative to.
        """


@dataclass(frozen=True, kw_only=True)
class ChannelComponentSpec(ComponentSpec):
    """Base of the components that act on channels of one kind named in the spec."""

    channels: tuple[str, ...]
    unit_keys: ClassVar[FieldUnits] = {}
    """The fields whose key may name a unit, e.g. ``{"amplitude": VALUE_UNITS}``."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", _channel_tuple(self.channels))

    @property
    def kind(self) -> str:
        """Kind of the component's channels ("length", "angle" or "rate")."""
        return CHANNEL_KINDS[self.channels[0]]

    def _set_float(self, key: str) -> float:
        value = as_float(key, getattr(self, key))
        object.__setattr__(self, key, value)
        return value

    def _check_motion(self, key: str, peak: float, peak_rate: float = 0.0) -> None:
        """Refuse a motion beyond the physical limits of :mod:`gimbal_sim.limits`.

        ``peak`` bounds |position| (the commanded rate, on a rate channel) and
        ``peak_rate`` |velocity|; on an angle channel the latter is the
        carrier's angular rate, held to the same :data:`~gimbal_sim.limits.MAX_RATE`
        as a command. ``key`` names the field the bound follows from.
        """
        limit, unit = AMPLITUDE_LIMITS[self.kind]
        if peak > limit:
            raise SpecError(
                f"{key} = {getattr(self, key)!r} gives a peak {self.kind} of {peak:.4g} {unit} "
                f"on {list(self.channels)}; allowed: ≤ {limit:.4g} {unit} "
                "(gimbal_sim.limits)"
            )
        if self.kind == "angle" and peak_rate > MAX_RATE:
            raise SpecError(
                f"{key} = {getattr(self, key)!r} gives a peak carrier rate of "
                f"{peak_rate / DEG:.4g} °/s on {list(self.channels)}; allowed: ≤ "
                f"{MAX_RATE / DEG:.4g} °/s (gimbal_sim.limits.MAX_RATE)"
            )

    def _set_floats(self, key: str) -> tuple[float, ...]:
        value = _float_tuple(key, getattr(self, key))
        object.__setattr__(self, key, value)
        return value

    @classmethod
    def from_mapping(
        cls, items: Mapping[str, Any], context: str = "", base_dir: str | Path | None = None
    ) -> Self:
        """The spec from ``channel`` (one name) or ``channels`` (a list) and the fields.

        A key of :attr:`unit_keys` may name its unit (``amplitude_deg``); its
        value is converted to SI. A failing check names the key as the user
        gave it.
        """
        where = f"{context}: " if context else ""
        given = dict(items)
        if "channel" in given:
            if "channels" in given:
                raise SpecError(f"{where}give channel or channels, not both")
            given["channels"] = given.pop("channel")
        try:
            kind = CHANNEL_KINDS[_channel_tuple(given.get("channels", ()))[0]]
            converted = _convert_units(given, cls.unit_keys, kind)
        except SpecError as err:
            raise SpecError(f"{where}{err}") from None
        try:
            return spec_from_mapping(cls, converted, context)
        except SpecError as err:
            # name the key the user typed when the failing check names its SI field
            message = str(err)
            typed = {
                field: key
                for key in given
                if key not in converted
                for field in cls.unit_keys
                if key.startswith(field + "_") and f" {field} = " in f" {message}"
            }
            if not typed:
                raise
            note = ", ".join(f"{key} = {given[key]!r}" for key in typed.values())
            raise SpecError(f"{message} (converted to SI from {note})") from None


def _convert_units(items: dict[str, Any], unit_keys: FieldUnits, kind: str) -> dict[str, Any]:
    """``items`` with each unit-named key replaced by its field, in SI."""
    out = dict(items)
    for name, by_kind in unit_keys.items():
        spellings = {name + (f"_{unit}" if unit else ""): unit for unit in by_kind[kind]}
        allowed = ", ".join(spellings)
        given = [k for k in items if k == name or k.startswith(name + "_")]
        for key in given:
            if key not in spellings:
                raise SpecError(
                    f"{key} = {items[key]!r} does not fit {kind} channels; allowed: {allowed}"
                )
        if len(given) > 1:
            raise SpecError(f"{' and '.join(given)} give {name} twice; use one of {allowed}")
        if given:
            key = given[0]
            unit = spellings[key]
            factor = units.factor(unit) if unit else 1.0
            value = out.pop(key)
            if isinstance(value, Sequence) and not isinstance(value, str):
                out[name] = tuple(as_float(f"{key}[{i}]", v) * factor for i, v in enumerate(value))
            else:
                out[name] = as_float(key, value) * factor
    return out


# -------------------------------------------------------------------------- profile


class Profile:
    """The sum of motion components over named channels.

    Conforms to :class:`gimbal_sim.stages.Profile`.

    Parameters
    ----------
    specs : sequence of component specs
        The components; each acts on its own channels.
    channels : sequence of str
        The profile's channels in array order, e.g.
        :data:`gimbal_sim.signals.CARRIER_CHANNELS` or
        :data:`gimbal_sim.signals.AXES`.
    """

    def __init__(self, specs: Sequence[ComponentSpec], channels: Sequence[str]) -> None:
        self.channels = tuple(channels)
        if len(set(self.channels)) != len(self.channels):
            raise SpecError(f"channels = {self.channels!r} names a channel twice")
        for name in self.channels:
            require_choice("channel", name, CHANNEL_KINDS)
        self.specs = tuple(specs)
        self._components: list[tuple[Component, slice | np.ndarray]] = []
        for i, spec in enumerate(self.specs):
            if not isinstance(spec, ComponentSpec):
                raise SpecError(
                    f"profile component {i} = {spec!r} is not a component spec; allowed: a "
                    "ComponentSpec (gimbal_sim.profiles.COMPONENTS lists the shipped ones)"
                )
            missing = [c for c in spec.channels if c not in self.channels]
            if missing:
                raise SpecError(
                    f"profile component {i} ({spec.type}): channel(s) {missing} not in this "
                    f"profile; allowed: {', '.join(self.channels)}"
                )
            index = as_slice([self.channels.index(c) for c in spec.channels])
            self._components.append((spec.build(), index))
        self._batch: int | None = None

    def reset(
        self, batch: int, rng: np.random.Generator, indices: np.ndarray | None = None
    ) -> None:
        """Start a new realisation for all batch elements, or only for ``indices``.

        Random components draw their phases (and amplitudes) here, from
        ``rng``, in component order; the other batch elements are untouched.
        Restarting one element alone (``indices`` of size 1) gives it exactly
        the realisation that ``reset(1, rng)`` gives a profile of one gimbal.
        """
        batch = require_batch(batch)
        selection = require_reset_indices(indices, batch)
        if selection is not None and self._batch != batch:
            raise SpecError(
                f"partial reset with batch = {batch} of a profile last reset with "
                f"batch = {self._batch}; reset all elements first"
            )
        for component, _ in self._components:
            component.reset(batch, rng, selection)
        self._batch = batch

    def evaluate(self, time: np.ndarray) -> Triple:
        """Position, velocity and acceleration at ``time``.

        Parameters
        ----------
        time : ndarray, shape (B,) or (B, T)
            Time of each batch element since its reset (s); a second axis
            evaluates a stretch of times per element at once.

        Returns
        -------
        position, velocity, acceleration : ndarray, shape time.shape + (C,)
            In the channels' SI units (m, rad, or rad/s for a rate channel)
            and their first two time derivatives, C = ``len(channels)``.
        """
        if self._batch is None:
            raise RuntimeError("Profile.evaluate called before reset")
        t = np.asarray(time, dtype=float)
        if t.ndim not in (1, 2) or t.shape[0] != self._batch:
            raise SpecError(
                f"time has shape {t.shape}; expected ({self._batch},) or ({self._batch}, T)"
            )
        require_finite_array("time", t)
        out = [np.zeros((*t.shape, len(self.channels))) for _ in range(3)]
        for component, index in self._components:
            for total, part in zip(out, component.evaluate(t), strict=True):
                total[..., index] += part
        return out[0], out[1], out[2]
