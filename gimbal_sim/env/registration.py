"""Every shipped scenario (``envs/*.toml``) as a Gymnasium id, ``gimbal_sim/<Name>-v0``.

``envs/sway.toml`` becomes ``gimbal_sim/Sway-v0``, ``envs/paper-static.toml``
``gimbal_sim/PaperStatic-v0``; each with the scenario's episode length
(``duration`` × ``control_rate`` steps) and a ``vector_entry_point``, so that
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``
gives the native :class:`~gimbal_sim.env.GimbalVectorEnv`. ``gimbal_sim/Gimbal-v0``
takes any scenario: ``gymnasium.make("gimbal_sim/Gimbal-v0", scenario="my.toml")``.

This module reads the files only for their length and description: importing
it stays cheap, and the environments are built only by ``make``.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from importlib import resources
from typing import Any

from gymnasium.envs.registration import register, registry

from gimbal_sim.scenario.names import NAMESPACE, VERSION, env_id
from gimbal_sim.validation import SpecError

ENTRY_POINT = "gimbal_sim.env.gimbal_env:GimbalEnv"
VECTOR_ENTRY_POINT = "gimbal_sim.env.vector_env:GimbalVectorEnv"
GENERIC = "Gimbal"


def shipped_envs() -> dict[str, dict]:
    """Environment id → {scenario, description, max_episode_steps} of every shipped scenario."""
    out = {}
    root = resources.files("gimbal_sim.envs")
    for path in sorted(root.iterdir(), key=lambda p: p.name):
        if not path.name.endswith(".toml"):
            continue
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        stem = path.name[: -len(".toml")]
        steps = round(float(data.get("duration", 5.0)) * float(data.get("control_rate", 1000.0)))
        out[env_id(stem)] = {
            "scenario": stem,
            "description": str(data.get("description", "")),
            "max_episode_steps": steps,
        }
    return out


def env_kwargs(env_id: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The registered id's constructor arguments updated with ``kwargs``, as
    ``gymnasium.make`` and ``make_vec`` merge them (for a vector env built outside
    Gymnasium, such as :class:`gimbal_sim.env.sb3.GimbalVecEnv`)."""
    if not (isinstance(env_id, str) and env_id.startswith(f"{NAMESPACE}/") and env_id in registry):
        ids = sorted(k for k in registry if k.startswith(f"{NAMESPACE}/"))
        raise SpecError(
            f"env_id = {env_id!r} is not a gimbal_sim environment id; allowed: {', '.join(ids)}"
        )
    return {**registry[env_id].kwargs, **kwargs}


def register_envs() -> None:
    """Register the shipped scenarios and the generic id (once per process)."""
    envs = shipped_envs()
    generic = f"{NAMESPACE}/{GENERIC}-{VERSION}"
    envs[generic] = {**envs[env_id("sway")], "description": "any scenario"}
    for name, entry in envs.items():
        if name in registry:
            continue
        register(
            id=name,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=entry["max_episode_steps"],
            kwargs={"scenario": entry["scenario"]},
        )
