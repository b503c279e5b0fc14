"""The linearized single-axis model of a rate-stabilized gimbal axis.

The payload (inertia J, rotor included) sits on a hinge whose rotor (inertia
a), bearing (viscous b) and cable (stiffness k) act on the motion relative to
the carrier (rate ω_c); a PI rate loop (kp, ki) acts on the payload's inertial
rate ω:

    J·ω̇ = a·ω̇_c − b(ω − ω_c) − k(θ − θ_c) − (kp + ki/s)·ω

so the base-motion isolation is

    ω/ω_c = (a·s² + b·s + k) / (J·s² + (b + kp)·s + k + ki).

It leaves out bearing friction, mass imbalance, the sensors and filter, the
loop's sample delay and the motor lag: a friction-free, imbalance-free plant
with ideal sensors follows it closely at low frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from gimbal_sim.plant import GimbalPlant

AXIS_INDEX = {"azimuth": 0, "elevation": 1}
_JOINTS = ("azimuth", "elevation")


@dataclass(frozen=True)
class AxisModel:
    """One axis's linear constants, SI units.

    Attributes
    ----------
    inertia : float
        J (kg·m²), the payload's effective inertia about the axis.
    rotor : float
        a (kg·m²), the armature (rotor) inertia, driven by the carrier.
    damping : float
        b (N·m·s/rad), viscous bearing damping.
    stiffness : float
        k (N·m/rad), cable stiffness.
    """

    inertia: float
    rotor: float
    damping: float
    stiffness: float

    @classmethod
    def of_plant(cls, plant: GimbalPlant, axis: str = "elevation") -> AxisModel:
        """The constants of ``axis`` of a built plant (its MuJoCo model)."""
        model = plant.model
        joint = model.joint(_JOINTS[AXIS_INDEX[axis]])
        dof = joint.dofadr[0]
        return cls(
            inertia=float(plant.effective_inertia[AXIS_INDEX[axis]]),
            rotor=float(model.dof_armature[dof]),
            damping=float(model.dof_damping[dof]),
            stiffness=float(model.jnt_stiffness[joint.id]),
        )

    def isolation(self, kp: float, ki: float) -> scipy.signal.TransferFunction:
        """ω/ω_c with PI gains ``kp`` (N·m·s/rad) and ``ki`` (N·m/rad)."""
        return scipy.signal.TransferFunction(
            [self.rotor, self.damping, self.stiffness],
            [self.inertia, self.damping + kp, self.stiffness + ki],
        )

    def isolation_db(self, kp: float, ki: float, frequency_hz: np.ndarray) -> np.ndarray:
        """20·log10|ω/ω_c| (dB) at each frequency (Hz)."""
        frequency = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        _, response = scipy.signal.freqresp(self.isolation(kp, ki), 2 * np.pi * frequency)
        return 20 * np.log10(np.abs(response))
