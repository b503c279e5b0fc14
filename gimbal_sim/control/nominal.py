"""What a model-based controller part assumes of the plant: per-axis design values.

The disturbance observer needs the axis inertia J and viscous friction b, the
friction feed-forward the Coulomb level and b. Each takes a value from, in
order: its own spec (a TOML key), the scenario's context keyword (the design
values of the scenario's model: ``inertia``, ``friction``, ``damping``, see
:mod:`gimbal_sim.plugins`), or the shipped ``gimbal.xml``'s values below.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gimbal_sim.validation import per_axis

SHIPPED_AXES = {
    "inertia": (1.109e-2, 2.890e-3),  # kg·m², about each axis at the zero pose, rotor included
    "friction": (0.03, 0.02),  # N·m, Coulomb (MJCF frictionloss)
    "damping": (5e-3, 3e-3),  # N·m·s/rad, viscous (MJCF damping)
}
"""Design values of the shipped ``gimbal.xml`` (models/README.md), per axis (az, el)."""


def axis_value(key: str, given: Any, context: Any) -> np.ndarray:
    """A per-axis design value (2,): ``given`` (the spec's), else ``context``, else the shipped.

    ``key`` is one of :data:`SHIPPED_AXES`.
    """
    for value in (given, context):
        if value is not None:
            return np.array(per_axis(key, value, minimum=0.0))
    return np.array(SHIPPED_AXES[key])
