"""The gimbal as a Gymnasium environment.

==================================  ==============================================
:class:`GimbalEnv`                  one gimbal (``gymnasium.make("gimbal_sim/Sway-v0")``)
:class:`GimbalVectorEnv`            N gimbals in one batch-first loop (``make_vec``)
:mod:`~gimbal_sim.env.observation`  the observation vector, its units and bounds
:mod:`~gimbal_sim.env.task`         the batch core both share: reward, truth, episode end
:mod:`~gimbal_sim.env.registration` scenario files → environment ids
:mod:`~gimbal_sim.env.rendering`    frames and the viewer
==================================  ==============================================

The classes are imported on first use, so ``import gimbal_sim`` (which
registers the ids) stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GimbalEnv", "GimbalVectorEnv"]


def __getattr__(name: str) -> Any:
    if name == "GimbalEnv":
        from gimbal_sim.env.gimbal_env import GimbalEnv

        return GimbalEnv
    if name == "GimbalVectorEnv":
        from gimbal_sim.env.vector_env import GimbalVectorEnv

        return GimbalVectorEnv
    raise AttributeError(f"module 'gimbal_sim.env' has no attribute {name!r}")
