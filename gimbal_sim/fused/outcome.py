"""The environment's observation, reward and info on the fast path: the general path's
own, one compiled row kernel both engines run (:mod:`gimbal_sim.env.outcome`).

:class:`FusedOutcome` is :class:`gimbal_sim.env.outcome.Outcome`; a composed tick
calls :func:`gimbal_sim.env.outcome.outcome_row` with its ``kernel_state()``.
"""

from gimbal_sim.env.outcome import Outcome as FusedOutcome

__all__ = ["FusedOutcome"]
