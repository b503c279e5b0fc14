"""The names of a shipped scenario, and the one resolver every entry point uses.

A shipped scenario ``envs/sway-dob.toml`` has three names, each accepted
wherever a scenario is asked for (:func:`gimbal_sim.scenario.loader.load_scenario`,
``gimbal-sim run --scenario`` and ``--disturbance``, ``tune``, ``sweep``,
:func:`gimbal_sim.tuning.tune`, ``gymnasium.make("gimbal_sim/Gimbal-v0",
scenario=...)``):

==========================  ==========================  ==========================
file stem                   id's name part              Gymnasium id
==========================  ==========================  ==========================
``sway-dob``                ``SwayDob``                 ``gimbal_sim/SwayDob-v0``
==========================  ==========================  ==========================

The name part is the CamelCase of the stem (:func:`env_name`). Anything else is
read as a TOML path. This module reads no file but the list of shipped ones,
so that :mod:`gimbal_sim.env.registration` can import it cheaply.
"""

from __future__ import annotations

import re
from importlib import resources

from gimbal_sim.validation import SpecError

NAMESPACE = "gimbal_sim"
"""The Gymnasium namespace of the shipped environments."""

VERSION = "v0"
"""The version suffix of every shipped environment id."""


def shipped_scenarios() -> list[str]:
    """File stems of the shipped scenarios (``envs/*.toml``), sorted."""
    root = resources.files("gimbal_sim.envs")
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def env_name(stem: str) -> str:
    """``paper-static`` → ``PaperStatic`` (CamelCase of a scenario file's name)."""
    return "".join(part.capitalize() for part in re.split(r"[-_\s]+", stem) if part)


def env_id(stem: str) -> str:
    """``sway-dob`` → ``gimbal_sim/SwayDob-v0``, the Gymnasium id of a shipped scenario."""
    return f"{NAMESPACE}/{env_name(stem)}-{VERSION}"


def shipped_stem(name: str) -> str | None:
    """The file stem of the shipped scenario called ``name`` (any of its three names), or None."""
    for stem in shipped_scenarios():
        if name in (stem, env_name(stem), env_id(stem)):
            return stem
    return None


def unknown_scenario(name: str) -> SpecError:
    """The error for a scenario ``name`` that is neither a file nor a shipped scenario's name.

    Every entry point raises this one, so the shipped names read the same everywhere.
    """
    names = ", ".join(f"{stem} ({env_name(stem)})" for stem in shipped_scenarios())
    return SpecError(
        f"scenario {name!r} is neither a TOML file nor a shipped scenario; shipped, by file "
        f"stem (id name): {names}; or the id {NAMESPACE}/<Name>-{VERSION}"
    )
