"""What an environment episode asks of the gimbal: the action's meaning and the reward.

A scenario's ``[env]`` table (or the environment's constructor) sets it:

.. code-block:: toml

    [env]
    action_mode = "rate"           # or "torque"
    max_rate_deg_per_s = 20.0      # rate mode: action ±1 ↦ ± this rate offset
    action_repeat = 1              # control ticks each action is held (one env step)
    rate_weight = 1.0              # reward weights (see TaskSpec)
    angle_weight = 1.0
    effort_weight = 0.01
    rate_scale_deg_per_s = 1.0     # the error that costs 1 per axis and tick
    angle_scale_deg = 0.1
    info_metrics = []              # ["jitter"]: info["los_jitter_urad"] too
    [env.randomize]                # domain randomization, per gimbal and reset
    inertia = [0.9, 1.1]           # factors on the nominal model
    friction = [0.5, 1.5]
    imbalance_m = 0.0005           # ± m, per payload axis
    outer_imbalance_m = 0.001      # ± m, per outer-frame axis
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from gimbal_sim.units import DEG
from gimbal_sim.validation import (
    SpecError,
    as_float,
    require_choice,
    require_int,
    require_nonnegative,
    require_positive,
    spec_from_mapping,
)

ACTION_MODES = ("rate", "torque")

INFO_METRICS = ("jitter",)
"""Metrics an environment adds to its info on request (``info_metrics``): ``"jitter"``,
``info["los_jitter_urad"]`` (2,) µrad, the line-of-sight jitter of the last complete
exposure window (:class:`gimbal_sim.env.task.JitterWindow`)."""

MAX_ACTION_REPEAT = 100_000
"""The largest ``action_repeat``: a bound that keeps a typo from becoming an endless step."""

FACTORS = ("inertia", "friction", "damping", "cable_stiffness")
"""The plant parameters a randomization scales (see :class:`gimbal_sim.plant.PlantVariation`)."""


@dataclass(frozen=True)
class Randomization:
    """Domain randomization: each gimbal's plant drawn anew at every reset.

    Attributes
    ----------
    inertia, friction, damping, cable_stiffness : (low, high) or None
        Ranges (> 0) of the factors on the nominal values, drawn uniformly.
    imbalance : float
        Half-width (m) of a uniform offset of the payload's centre of mass,
        per payload axis.
    outer_imbalance : float
        Half-width (m) of a uniform offset of the outer frame's centre of
        mass, per outer-frame axis.

    TOML (``[env.randomize]``): the same keys, ``imbalance_m`` and
    ``outer_imbalance_m`` for the offsets.
    """

    inertia: tuple[float, float] | None = None
    friction: tuple[float, float] | None = None
    damping: tuple[float, float] | None = None
    cable_stiffness: tuple[float, float] | None = None
    imbalance: float = 0.0
    outer_imbalance: float = 0.0

    def __post_init__(self) -> None:
        for key in FACTORS:
            value = getattr(self, key)
            if value is None:
                continue
            if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != 2:
                raise SpecError(f"{key} = {value!r}; a range [low, high] of factors is required")
            low, high = (as_float(key, v) for v in value)
            if not 0 < low <= high:
                raise SpecError(f"{key} = {list(value)}; allowed: 0 < low ≤ high")
            object.__setattr__(self, key, (low, high))
        for key in ("imbalance", "outer_imbalance"):
            object.__setattr__(self, key, as_float(key, getattr(self, key)))
            require_nonnegative(key, getattr(self, key))

    @property
    def active(self) -> bool:
        return (
            self.imbalance > 0
            or self.outer_imbalance > 0
            or any(getattr(self, k) is not None for k in FACTORS)
        )

    def draw(self, rng: Any) -> dict[str, Any]:
        """One gimbal's variation: the keyword arguments of ``PlantVariation``, drawn from
        ``rng`` in a fixed order (the factors as listed, then the two offsets)."""
        out: dict[str, Any] = {}
        for key in FACTORS:
            value = getattr(self, key)
            if value is not None:
                out[key] = float(rng.uniform(*value))
        if self.imbalance > 0:
            out["imbalance"] = tuple(rng.uniform(-self.imbalance, self.imbalance, 3).tolist())
        if self.outer_imbalance > 0:
            half = self.outer_imbalance
            out["outer_imbalance"] = tuple(rng.uniform(-half, half, 3).tolist())
        return out

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], context: str) -> Randomization:
        items = dict(table)
        for key in ("imbalance", "outer_imbalance"):
            if f"{key}_m" in items:
                items[key] = items.pop(f"{key}_m")
        return spec_from_mapping(cls, items, context)


@dataclass(frozen=True)
class TaskSpec:
    """Action mode and reward of a gimbal environment (SI inside).

    Per control tick, with e_a the line-of-sight rate error of axis a
    against the scenario's reference rate (rad/s), θ_a the pointing error
    ∫e_a dt since the reset (rad) and u_a the delivered motor torque over the
    torque limit, each term the mean over the two axes,

    .. math::

        r = -\\tfrac{1}{2} \\sum_{a} \\Big[ w_\\omega \\big(\\tfrac{e_a}{s_\\omega}\\big)^2
            + w_\\theta \\big(\\tfrac{\\theta_a}{s_\\theta}\\big)^2
            + w_u u_a^2 \\Big],

    so a well-stabilized tick (errors far below the scales, little torque)
    is worth nearly 0, and a tick with every error at its scale costs
    w_ω + w_θ (2 with the default weights). An environment step is
    ``action_repeat`` ticks with one action; its reward is the mean of
    theirs, so the reward's scale does not depend on the repeat.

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
    action_repeat : int
        Control ticks per environment step (1 to ``MAX_ACTION_REPEAT``): the
        agent's action is held that many ticks while the sensors, filter and
        (rate mode) controller keep running at the control rate; the step
        observes the last tick. A policy then acts at control rate /
        ``action_repeat`` and an episode has that many times fewer steps,
        which lengthens the horizon a discount factor sees.
    rate_weight, angle_weight, effort_weight : float
        w_ω, w_θ, w_u, ≥ 0.
    rate_scale : float
        s_ω (rad/s), > 0; TOML ``rate_scale_deg_per_s``.
    angle_scale : float
        s_θ (rad), > 0; TOML ``angle_scale_deg``.
    randomize : Randomization
        Physical parameters drawn per gimbal at every reset (none by default).
    info_metrics : tuple of str
        Names from :data:`INFO_METRICS` whose values the info carries too (none by
        default, so the default step computes none).
    """

    action_mode: str = "rate"
    max_rate: float = 20.0 * DEG
    action_repeat: int = 1
    rate_weight: float = 1.0
    angle_weight: float = 1.0
    effort_weight: float = 0.01
    rate_scale: float = 1.0 * DEG
    angle_scale: float = 0.1 * DEG
    randomize: Randomization = field(default_factory=Randomization)
    info_metrics: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.info_metrics, str) or not isinstance(self.info_metrics, Sequence):
            raise SpecError(
                f"info_metrics = {self.info_metrics!r} is not a list of names; allowed "
                f"names: {', '.join(INFO_METRICS)}"
            )
        for name in self.info_metrics:
            require_choice("info_metrics", name, INFO_METRICS)
        object.__setattr__(self, "info_metrics", tuple(self.info_metrics))
        require_choice("action_mode", self.action_mode, ACTION_MODES)
        require_int("action_repeat", self.action_repeat, 1, MAX_ACTION_REPEAT)
        if isinstance(self.randomize, Mapping):
            object.__setattr__(
                self, "randomize", Randomization.from_mapping(self.randomize, "randomize")
            )
        if not isinstance(self.randomize, Randomization):
            raise SpecError(f"randomize = {self.randomize!r} is not a table of ranges")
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
        for key, name in (
            ("max_rate_deg_per_s", "max_rate"),
            ("rate_scale_deg_per_s", "rate_scale"),
            ("angle_scale_deg", "angle_scale"),
        ):
            if key in items:
                if name in items:
                    raise SpecError(f"{context}: give {name} or {key}, not both")
                items[name] = as_float(f"{context} {key}", items.pop(key)) * DEG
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
