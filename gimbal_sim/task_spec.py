"""What an environment episode asks of the gimbal: the action's meaning and the reward.

A scenario's ``[env]`` table (or the environment's constructor) sets it:

.. code-block:: toml

    [env]
    action_mode = "rate"           # or "torque"
    max_rate_deg_per_s = 20.0      # rate mode: action ±1 ↦ ± this rate offset
    rate_weight = 1.0              # reward weights (see TaskSpec)
    angle_weight = 1.0
    effort_weight = 0.01
    rate_scale_deg_per_s = 1.0     # the error that costs 1 per axis and tick
    angle_scale_deg = 0.1
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from gimbal_sim.units import DEG
from gimbal_sim.validation import (
    SpecError,
    as_float,
    require_choice,
    require_nonnegative,
    require_positive,
    spec_from_mapping,
)

ACTION_MODES = ("rate", "torque")


@dataclass(frozen=True)
class TaskSpec:
    """Action mode and reward of a gimbal environment (SI inside).

    Per control tick, with e_a the line-of-sight rate error of axis a
    against the scenario's reference rate (rad/s), θ_a the pointing error
    ∫e_a dt since the reset (rad) and u_a the delivered motor torque over the
    torque limit,

    .. math::

        r = -\\sum_{a} \\Big[ w_\\omega \\big(\\tfrac{e_a}{s_\\omega}\\big)^2
            + w_\\theta \\big(\\tfrac{\\theta_a}{s_\\theta}\\big)^2
            + w_u u_a^2 \\Big],

    so a well-stabilized tick (errors far below the scales, little torque)
    is worth nearly 0, and an error of one scale costs 1 per axis.

    Attributes
    ----------
    action_mode : {"rate", "torque"}
        ``"rate"``: the action (2,) in [−1, 1] times ``max_rate`` is added to
        the scenario's rate command; the built-in filter and controller close
        the loop (the zero action runs the scenario as it is). ``"torque"``:
        the action times the torque limit is the motor torque; the agent
        replaces the controller.
    max_rate : float
        rad/s; TOML ``max_rate_deg_per_s``.
    rate_weight, angle_weight, effort_weight : float
        w_ω, w_θ, w_u, ≥ 0.
    rate_scale : float
        s_ω (rad/s), > 0; TOML ``rate_scale_deg_per_s``.
    angle_scale : float
        s_θ (rad), > 0; TOML ``angle_scale_deg``.
    """

    action_mode: str = "rate"
    max_rate: float = 20.0 * DEG
    rate_weight: float = 1.0
    angle_weight: float = 1.0
    effort_weight: float = 0.01
    rate_scale: float = 1.0 * DEG
    angle_scale: float = 0.1 * DEG

    def __post_init__(self) -> None:
        require_choice("action_mode", self.action_mode, ACTION_MODES)
        for name in ("max_rate", "rate_scale", "angle_scale"):
            object.__setattr__(self, name, as_float(name, getattr(self, name)))
            require_positive(name, getattr(self, name))
        for name in ("rate_weight", "angle_weight", "effort_weight"):
            object.__setattr__(self, name, as_float(name, getattr(self, name)))
            require_nonnegative(name, getattr(self, name))

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], context: str = "[env]") -> TaskSpec:
        """From a TOML ``[env]`` table; angles and rates in degrees where the key says so."""
        if not isinstance(table, Mapping):
            raise SpecError(f"{context} = {table!r} is not a table")
        items = dict(table)
        for key, field in (
            ("max_rate_deg_per_s", "max_rate"),
            ("rate_scale_deg_per_s", "rate_scale"),
            ("angle_scale_deg", "angle_scale"),
        ):
            if key in items:
                if field in items:
                    raise SpecError(f"{context}: give {field} or {key}, not both")
                items[field] = as_float(f"{context} {key}", items.pop(key)) * DEG
        return spec_from_mapping(cls, items, context)

    def with_overrides(self, **changes: Any) -> TaskSpec:
        """A copy with some fields changed (None leaves a field as it is)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise SpecError(
                f"unknown task setting(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(sorted(known))}"
            )
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update({k: v for k, v in changes.items() if v is not None})
        return TaskSpec(**values)
