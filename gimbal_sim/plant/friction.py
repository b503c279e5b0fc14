"""Bearing friction with stiction and a Stribeck curve, on MuJoCo's own friction constraint.

Per gimbal axis the friction torque is (Simscape's rotational-friction
parameterization)

.. math::

    T_f(\\omega) = \\big[T_C + (T_{brk} - T_C)\\,e^{-(\\omega/\\omega_s)^2}\\big]
                   \\operatorname{sign}\\omega + b\\,\\omega

while sliding, and any torque up to T_brk while stuck (ω = 0), with T_C the
Coulomb torque (``friction``), T_brk the breakaway torque, ω_s the Stribeck
velocity and b the viscous coefficient (``damping``).

How it is built in MuJoCo:

- **Stick and breakaway**: the joint's ``frictionloss`` is set to T_brk and
  the noslip solver is turned on (``<option noslip_iterations>``, at least
  :data:`NOSLIP_ITERATIONS`). ``frictionloss`` alone is a soft constraint that
  lets a joint creep under a torque below it, at a rate set by the
  constraint's ``solref`` (3.6e-3 rad/s at half the Coulomb torque on the
  shipped elevation axis); noslip projects that creep out exactly and leaves
  sliding unchanged.
- **Stribeck drop**: while sliding, the constraint resists with T_brk; an
  applied joint torque (``qfrc_applied``, written before every ``mj_step``
  from that step's starting velocity)

  .. math::

      \\tau_a(\\omega) = (T_{brk} - T_C)\\,\\big(1 - e^{-(\\omega/\\omega_s)^2}\\big)
                         \\operatorname{sign}\\omega

  gives part of it back, so that T_brk − τ_a follows the curve above. τ_a is
  0 at ω = 0 and continuous, so it never acts on a stuck joint.
- **Viscous**: ``damping`` (MuJoCo integrates it implicitly).

No pre-sliding (bristle) compliance: a LuGre state (MuJoCo offers one only
inside the ``dcmotor`` actuator) would need a stiff bristle integration for
a displacement of micro-radians, below anything the rate loops resolve.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gimbal_sim.indexing import as_slice
from gimbal_sim.plant.model import GimbalParameters, ModelLayout, check_breakaway
from gimbal_sim.validation import per_axis

NOSLIP_ITERATIONS = 10
"""noslip iterations when stiction is on: enough for exactly zero creep on the shipped model."""


class StribeckFriction:
    """The Stribeck torque τ_a of every gimbal, applied before each physics step.

    Parameters
    ----------
    dofs : int array (2,)
        The gimbal axes' dof indices.
    drop : ndarray (2,), N·m
        T_brk − T_C per axis (nominal model).
    stribeck_velocity : ndarray (2,), rad/s
        ω_s per axis.
    """

    def __init__(self, dofs: np.ndarray, drop: np.ndarray, stribeck_velocity: np.ndarray) -> None:
        self._dofs = as_slice(dofs)
        self._drop = np.asarray(drop, dtype=float)
        self._inverse_velocity = 1.0 / np.asarray(stribeck_velocity, dtype=float)
        self._amplitude = np.zeros((0, 2))  # each gimbal's T_brk − T_C (B, 2)
        self._qvel: list[np.ndarray] = []
        self._qfrc: list[np.ndarray] = []

    def allocate(self, data: list[mujoco.MjData]) -> None:
        """Hold live views on the velocities and applied forces of these ``MjData``."""
        self._qvel = [d.qvel for d in data]
        self._qfrc = [d.qfrc_applied for d in data]
        self._amplitude = np.tile(self._drop, (len(data), 1))

    def vary(self, index: int, friction_factor: float) -> None:
        """Scale gimbal ``index``'s drop with its friction factor (as its T_brk and T_C)."""
        self._amplitude[index] = friction_factor * self._drop

    def torque(self, omega: np.ndarray) -> np.ndarray:
        """τ_a (N·m) at joint rates ``omega`` (B, 2) rad/s."""
        x = omega * self._inverse_velocity
        # |τ_a| is 0 at ω = 0, so copysign's ±0 there is the sign function's 0
        return np.copysign(self._amplitude * -np.expm1(-x * x), omega)

    def apply(self) -> None:
        """Write τ_a of every gimbal's present joint rates into its ``qfrc_applied``."""
        dofs = self._dofs
        torque = self.torque(np.array(self._qvel)[:, dofs])
        for target, row in zip(self._qfrc, torque, strict=True):
            target[dofs] = row


def install_friction(
    model: mujoco.MjModel, layout: ModelLayout, p: GimbalParameters
) -> tuple[np.ndarray, StribeckFriction | None]:
    """Turn on stiction and the Stribeck curve in ``model`` where ``p`` asks for them.

    Returns the Coulomb torque T_C per axis (N·m) and the Stribeck stage
    (None when T_brk = T_C on both axes, or no breakaway torque is given: the
    ideal plant, untouched).
    """
    coulomb = model.dof_frictionloss[layout.gimbal_dof].copy()
    if p.breakaway_torque is None:
        return coulomb, None
    check_breakaway(coulomb, p)
    breakaway = np.array(per_axis("breakaway_torque", p.breakaway_torque))
    model.dof_frictionloss[layout.gimbal_dof] = breakaway
    model.opt.noslip_iterations = max(int(model.opt.noslip_iterations), NOSLIP_ITERATIONS)
    drop = breakaway - coulomb
    if not np.any(drop > 0):
        return coulomb, None
    velocity = np.array(per_axis("stribeck_velocity", p.stribeck_velocity))
    return coulomb, StribeckFriction(layout.gimbal_dof, drop, velocity)
