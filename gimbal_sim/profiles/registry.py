"""The registry of profile components: every spec class by ``type`` name, and the
builders that read a TOML table (or a list of them) through it.

It imports every waveform module, which import only :mod:`~gimbal_sim.profiles.base`,
so a new component is added here and nowhere else (package docstring).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gimbal_sim.profiles.base import ComponentSpec, Profile
from gimbal_sim.profiles.periodic import (
    BumpsSpec,
    ChirpSpec,
    ConstantSpec,
    MultiSineSpec,
    SineSpec,
    SquareSpec,
)
from gimbal_sim.profiles.random_vibration import RandomVibrationSpec
from gimbal_sim.profiles.replay import CsvReplaySpec
from gimbal_sim.profiles.standards import StandardVibrationSpec
from gimbal_sim.validation import SpecError, require_choice

COMPONENTS: tuple[type[ComponentSpec], ...] = (
    ConstantSpec,
    SineSpec,
    MultiSineSpec,
    SquareSpec,
    BumpsSpec,
    ChirpSpec,
    RandomVibrationSpec,
    CsvReplaySpec,
    StandardVibrationSpec,
)
"""Every component spec class, in the order error messages list them."""

COMPONENT_TYPES: dict[str, type[ComponentSpec]] = {cls.type: cls for cls in COMPONENTS}
"""Component spec class of each ``type`` name accepted by :func:`component_from_mapping`."""


def component_from_mapping(
    mapping: Mapping[str, Any], context: str = "", base_dir: str | Path | None = None
) -> ComponentSpec:
    """Build a component spec from a TOML table or dict.

    ``type`` selects the component (:data:`COMPONENT_TYPES`);
    the spec class reads the rest (:meth:`ComponentSpec.from_mapping`):
    ``channel`` (one name) or ``channels`` (a list), value keys with a unit
    suffix (package docstring), a CSV ``path`` relative to ``base_dir`` when
    given (e.g. the folder of the TOML file).
    """
    items = dict(mapping)
    type_name = items.pop("type", None)
    try:
        require_choice("type", type_name, COMPONENT_TYPES)
    except SpecError as err:
        raise SpecError(f"{context}: {err}" if context else str(err)) from None
    return COMPONENT_TYPES[type_name].from_mapping(items, context, base_dir)


def make_profile(
    components: Sequence[ComponentSpec | Mapping[str, Any]],
    channels: Sequence[str],
    base_dir: str | Path | None = None,
) -> Profile:
    """A :class:`Profile` from component specs or TOML tables/dicts.

    Parameters
    ----------
    components : sequence of specs or mappings
        E.g. ``[{"type": "sine", "channel": "pitch", "amplitude_deg": 2,
        "frequency_hz": 1}]``; see :func:`component_from_mapping`. An empty
        sequence is the zero profile.
    channels : sequence of str
        The profile's channels in array order.
    base_dir : str or Path, optional
        Folder against which relative CSV paths are resolved.
    """
    if isinstance(components, Mapping | str):
        raise SpecError(f"components = {components!r} is not a list of components")
    specs = [
        component_from_mapping(c, f"profile component {i}", base_dir)
        if isinstance(c, Mapping)
        else c
        for i, c in enumerate(components)
    ]
    return Profile(specs, channels)
