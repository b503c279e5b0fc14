"""The linear single-axis model of a rate-stabilized gimbal axis.

The payload (inertia J, rotor included) sits on a hinge whose rotor (inertia
a), bearing (viscous b) and cable (stiffness k) act on the motion relative to
the carrier (rate ω_c); a PI rate loop (kp, ki) acts on the payload's inertial
rate ω:

    J·ω̇ = a·ω̇_c − b(ω − ω_c) − k(θ − θ_c) − (kp + ki/s)·ω

so the ideal base-motion isolation (:meth:`AxisModel.isolation`) is

    ω/ω_c = (a·s² + b·s + k) / (J·s² + (b + kp)·s + k + ki).

It leaves out bearing friction, mass imbalance, the sensors and filter, the
loop's sample delay and the motor lag: a friction-free, imbalance-free plant
with ideal sensors follows it closely at low frequency. The functions below
add what it leaves out but the nonlinear paths, as frequency responses.

One axis of the gimbal: the payload (inertia J about the axis, rotor
included) on a hinge whose rotor (inertia a), viscous bearing (b) and cable
(k) act on the motion relative to the carrier (rate ω_c), driven by a motor of
electrical lag τ_m. The sampled-data loop (period T) measures the rate at
t_k, filters it (H), and the PI controller C(z) = kp + ki·T/(z − 1) (forward
Euler, as :class:`~gimbal_sim.control.RateController`) computes a torque that
is applied, held, over [t_{k+1}, t_{k+2}): one sample of delay z⁻¹ on top of
the zero-order hold.

Two responses are given, both as complex arrays over frequency:

* :func:`noise_to_output`, exact for the discrete loop: with G_θ, G_ω, G_α the
  ZOH-sampled responses from the held torque to the angle, rate and angular
  acceleration at the sample instants (:meth:`AxisModel.sampled`), and a
  filter seen as a row H = [H_θ, H_ω, H_α] over the measurements (θ_acc,
  ω_gyro, α_acc; a gyro-only filter has H = [0, H, 0]), the gyro error n
  reaches the true rate as

  .. math::

      \\frac{\\omega}{n} = \\frac{-G_\\omega C z^{-1} H_\\omega}
                              {1 + C z^{-1} (H_\\theta G_\\theta + H_\\omega G_\\omega
                               + H_\\alpha G_\\alpha)}.

* :func:`isolation`, the carrier-to-line-of-sight rate ratio (the model of
  ``tests/test_loop.py``, with the loop's delay, hold, motor lag and filter):

  .. math::

      \\frac{\\omega}{\\omega_c} = \\frac{a s^2 + b s + k}
          {J s^2 + b s + k + s\\,L(s)},\\qquad
      L = C z^{-1} \\frac{1 - e^{-sT}}{sT} \\frac{1}{\\tau_m s + 1}
          \\left(\\frac{H_\\theta}{s} + H_\\omega + s H_\\alpha\\right),

  with z = e^{sT}, s = j2πf; a hybrid approximation, close below the
  Nyquist frequency.

:func:`kalman_row`, :func:`lowpass_row` and :func:`fir_row` give the H rows of
the shipped filters as linear time-invariant filters.

Both responses and :func:`open_loop` take an optional torque-shaping response
S (the controller's notch/low-pass/lead-lag chain,
:meth:`gimbal_sim.control.shaping.TorqueShaping.response`), which multiplies C.

**Structural mode.** With a compliant joint between the motor side (J_m, the
rotor and the frame the axis's joint moves, where the bearing b and the cable
k act) and the load side (J_l, carrying the payload and its sensors), stiffness
k_s and damping c_s (:mod:`gimbal_sim.plant_compliance`), the torque reaches
the load-side (gyro) angle through

.. math::

    G(s) = \\frac{\\theta_l}{\\tau} = \\frac{Z}{D},\\quad Z = c_s s + k_s,\\quad
    D = (J_m s^2 + b s + k + Z)(J_l s^2 + Z) - Z^2,

and the motor side (encoder) through (J_l s² + Z)/D. A rigid axis is the
limit Z → ∞, G = 1/(J s² + b s + k), J = J_m + J_l. The carrier reaches the
load through the motor side, θ_l/θ_c = (a s² + b s + k)·G/(1 + s L G), which is
the isolation above for a rigid axis. :meth:`AxisModel.plant` gives G's
polynomials; every response above uses them, so the loop models include the
mode whenever :meth:`AxisModel.of_plant` finds one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from gimbal_sim.control.shaping import TorqueShaping
from gimbal_sim.filters import (
    ForwardLinearPredictor,
    FusionKalmanFilter,
    LowPassFilter,
    PassThrough,
)
from gimbal_sim.filters.kalman import FusionModel, steady_state_gain
from gimbal_sim.plant import GimbalPlant
from gimbal_sim.plant_compliance import mode_dofs, two_inertias

AXIS_INDEX = {"azimuth": 0, "elevation": 1}
_JOINTS = ("azimuth", "elevation")
_MOTORS = ("azimuth_motor", "elevation_motor")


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
    motor_time_constant : float
        τ_m (s), the motor's electrical lag (used by the sampled-loop responses).
    dt : float
        T (s), the control period (used by the sampled-loop responses).
    load_inertia : float
        J_l (kg·m²), the load side of a structural mode (part of J); 0 for a
        rigid axis.
    mode_stiffness, mode_damping : float
        k_s (N·m/rad) and c_s (N·m·s/rad) of the mode's compliant joint.

    The loop's torque acts one control period after the sample it was computed
    from, whatever its physics rate (:mod:`gimbal_sim.loop`, Timing), so the
    sampled responses need no sample offset.
    """

    inertia: float
    rotor: float
    damping: float
    stiffness: float
    motor_time_constant: float = 0.0
    dt: float = 1e-3
    load_inertia: float = 0.0
    mode_stiffness: float = 0.0
    mode_damping: float = 0.0

    @classmethod
    def of_plant(cls, plant: GimbalPlant, axis: str = "elevation", dt: float = 1e-3) -> AxisModel:
        """The constants of ``axis`` of a built plant (its MuJoCo model), control period ``dt``."""
        model = plant.model
        index = AXIS_INDEX[axis]
        joint = model.joint(_JOINTS[index])
        dof = joint.dofadr[0]
        mode = {}
        mode_dof = mode_dofs(model)[index]
        if mode_dof >= 0:
            mode = {
                "load_inertia": two_inertias(model, index)[1],
                "mode_stiffness": float(model.jnt_stiffness[model.dof_jntid[mode_dof]]),
                "mode_damping": float(model.dof_damping[mode_dof]),
            }
        return cls(
            inertia=float(plant.effective_inertia[index]),
            rotor=float(model.dof_armature[dof]),
            damping=float(model.dof_damping[dof]),
            stiffness=float(model.jnt_stiffness[joint.id]),
            motor_time_constant=float(model.actuator(_MOTORS[index]).dynprm[0]),
            dt=dt,
            **mode,
        )

    @property
    def compliant(self) -> bool:
        """Whether the axis has a structural mode (a load side and a compliant joint)."""
        return self.load_inertia > 0 and self.mode_stiffness > 0

    def plant(self, side: str = "load") -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (descending powers of s) of torque → angle.

        ``side`` ``"load"``: the load-side (payload, gyro) angle, G = Z/D of
        the module docstring; ``"motor"``: the motor-side (encoder) angle,
        (J_l s² + Z)/D. A rigid axis has one side: 1/(J s² + b s + k).
        """
        rigid = np.array([self.inertia, self.damping, self.stiffness])
        if not self.compliant:
            return np.array([1.0]), rigid
        jl = self.load_inertia
        coupling = np.array([self.mode_damping, self.mode_stiffness])
        load = np.polyadd([jl, 0.0, 0.0], coupling)
        motor = np.polyadd([self.inertia - jl, self.damping, self.stiffness], coupling)
        den = np.polysub(np.polymul(motor, load), np.polymul(coupling, coupling))
        if side == "load":
            return coupling, den
        if side == "motor":
            return load, den
        raise ValueError(f"side = {side!r}; allowed: 'load', 'motor'")

    def torque_to_rate(self, frequency: np.ndarray, side: str = "load") -> np.ndarray:
        """The continuous response torque → rate (rad/s per N·m) of ``side`` at ``frequency``
        (Hz): s·num/den of :meth:`plant`, without the motor lag."""
        s = 2j * np.pi * np.asarray(frequency, dtype=float)
        num, den = self.plant(side)
        return s * np.polyval(num, s) / np.polyval(den, s)

    def resonance_hz(self) -> tuple[float, float]:
        """(anti-resonance, resonance) in Hz of the undamped two-inertia mode:
        √(k_s/J_l)/2π and √(k_s J/(J_m J_l))/2π."""
        if not self.compliant:
            raise ValueError("a rigid axis has no structural mode")
        jl, jm = self.load_inertia, self.inertia - self.load_inertia
        anti = np.sqrt(self.mode_stiffness / jl)
        return anti / (2 * np.pi), anti * np.sqrt(self.inertia / jm) / (2 * np.pi)

    def isolation(self, kp: float, ki: float) -> signal.TransferFunction:
        """The ideal ω/ω_c with PI gains ``kp`` (N·m·s/rad) and ``ki`` (N·m/rad)."""
        return signal.TransferFunction(
            [self.rotor, self.damping, self.stiffness],
            [self.inertia, self.damping + kp, self.stiffness + ki],
        )

    def isolation_db(self, kp: float, ki: float, frequency_hz: np.ndarray) -> np.ndarray:
        """20·log10|ω/ω_c| (dB) of :meth:`isolation` at each frequency (Hz)."""
        frequency = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        _, response = signal.freqresp(self.isolation(kp, ki), 2 * np.pi * frequency)
        return 20 * np.log10(np.abs(response))

    def z(self, frequency: np.ndarray) -> np.ndarray:
        """z = e^{j2πfT} at ``frequency`` (Hz)."""
        return np.exp(2j * np.pi * np.asarray(frequency) * self.dt)

    def sampled(self, frequency: np.ndarray) -> np.ndarray:
        """G_θ, G_ω, G_α (3, F): held torque → angle, rate, angular acceleration at t_k.

        ZOH discretization (``scipy.signal.cont2discrete``) of the motor lag
        times s^i·G(s), i = 0, 1, 2, G the load side's :meth:`plant`
        (1/(J s² + b s + k) for a rigid axis).
        """
        num, den = self.plant()
        den = np.polymul([self.motor_time_constant, 1.0], den)
        out = []
        for power in range(3):
            numerator = np.polymul(num, [1.0] + [0.0] * power)
            numd, dend, _ = signal.cont2discrete((numerator, den), self.dt, method="zoh")
            _, h = signal.freqz(np.ravel(numd), dend, worN=2 * np.pi * frequency * self.dt)
            out.append(h)
        return np.array(out)

    def controller(self, kp: float, ki: float, frequency: np.ndarray) -> np.ndarray:
        """C(z) = kp + ki·T/(z − 1) at ``frequency``."""
        return kp + ki * self.dt / (self.z(frequency) - 1.0)


def gyro_row(h: np.ndarray) -> np.ndarray:
    """The H row (3, F) of a filter of the gyro alone with response ``h`` (F,)."""
    zero = np.zeros_like(h)
    return np.array([zero, h, zero])


def lowpass_row(sos: np.ndarray, frequency: np.ndarray, dt: float) -> np.ndarray:
    """H row of a second-order-section low-pass (exact)."""
    _, h = signal.sosfreqz(sos, worN=2 * np.pi * np.asarray(frequency) * dt)
    return gyro_row(h)


def fir_row(weights: np.ndarray, frequency: np.ndarray, dt: float) -> np.ndarray:
    """H row of the forward linear predictor at fixed weights: Σᵢ wᵢ z^{−(i+1)}."""
    _, h = signal.freqz(np.concatenate([[0.0], weights]), worN=2 * np.pi * frequency * dt)
    return gyro_row(h)


def kalman_row(model: FusionModel, axis: int, frequency: np.ndarray, dt: float) -> np.ndarray:
    """H row (3, F) of the fusion Kalman filter at its steady-state gain K∞.

    x̂_k = F x̂_{k−1} + K∞ z_k with F = (I − K∞C)A, so the rate estimate is
    e_ωᵀ z(zI − F)⁻¹K∞ Z(z). Columns of the measurements the axis lacks are 0.
    """
    gain, _ = steady_state_gain(model.A, model.C, model.Q, model.R)
    n = model.A.shape[0]
    f = (np.eye(n) - gain @ model.C) @ model.A
    out_row = model.states.index((axis, "rate"))
    names = ("angle", "rate", "angular_acceleration")
    row = np.zeros((3, len(frequency)), dtype=complex)
    for i, zi in enumerate(np.exp(2j * np.pi * np.asarray(frequency) * dt)):
        response = zi * np.linalg.solve(zi * np.eye(n) - f, gain)[out_row]
        for m, meas in enumerate(model.measurements):
            if meas[0] == axis:
                row[names.index(meas[1]), i] = response[m]
    return row


def filter_row(filt, axis: int, frequency: np.ndarray, dt: float) -> np.ndarray:
    """H row of a shipped filter as it stands (after a reset): pass-through, low-pass,
    Kalman (steady state) or FLP (its current weights, averaged over the batch)."""
    if isinstance(filt, LowPassFilter):
        return lowpass_row(filt.sos, frequency, dt)
    if isinstance(filt, FusionKalmanFilter):
        return kalman_row(filt.model, axis, frequency, dt)
    if isinstance(filt, ForwardLinearPredictor):
        return fir_row(filt.weights[:, axis].mean(axis=0), frequency, dt)
    if isinstance(filt, PassThrough):
        return gyro_row(np.ones(np.size(frequency), complex))
    raise TypeError(f"no linear model of the filter {filt!r}")


def shaping_of(controller: object, frequency: np.ndarray, dt: float) -> np.ndarray | None:
    """The torque-shaping response (2, F) inside a controller (through its wrappers'
    ``inner``), at ``frequency`` (Hz) and control period ``dt``; None without shaping."""
    while controller is not None:
        if isinstance(controller, TorqueShaping):
            return controller.response(frequency, dt)
        controller = getattr(controller, "inner", None)
    return None


def _shaped(
    axis: AxisModel, kp: float, ki: float, frequency: np.ndarray, shaping: np.ndarray | None
) -> np.ndarray:
    """C(z)·S(z)·z⁻¹: the controller, the torque shaping (1 when None) and the sample delay."""
    loop = axis.controller(kp, ki, frequency) / axis.z(frequency)
    return loop if shaping is None else loop * shaping


def open_loop(
    axis: AxisModel,
    kp: float,
    ki: float,
    row: np.ndarray,
    frequency: np.ndarray,
    shaping: np.ndarray | None = None,
) -> np.ndarray:
    """The discrete loop gain C S z⁻¹ (H_θ G_θ + H_ω G_ω + H_α G_α) at ``frequency`` (Hz).

    Its return difference 1 + L is the denominator of :func:`noise_to_output`;
    gain and phase margins are read from it (−1 crossing).
    """
    return _shaped(axis, kp, ki, frequency, shaping) * np.sum(row * axis.sampled(frequency), 0)


def noise_to_output(
    axis: AxisModel,
    kp: float,
    ki: float,
    row: np.ndarray,
    frequency: np.ndarray,
    shaping: np.ndarray | None = None,
) -> np.ndarray:
    """ω/n of the discrete loop (module docstring) at ``frequency`` (Hz)."""
    g = axis.sampled(frequency)
    loop = _shaped(axis, kp, ki, frequency, shaping)
    return -g[1] * loop * row[1] / (1.0 + loop * np.sum(row * g, axis=0))


def isolation(
    axis: AxisModel,
    kp: float,
    ki: float,
    row: np.ndarray,
    frequency: np.ndarray,
    shaping: np.ndarray | None = None,
) -> np.ndarray:
    """ω/ω_c, line-of-sight over carrier rate (module docstring), at ``frequency`` (Hz)."""
    s = 2j * np.pi * np.asarray(frequency)
    t = axis.dt
    hold = (1.0 - np.exp(-s * t)) / (s * t)
    motor = 1.0 / (axis.motor_time_constant * s + 1.0)
    seen = row[0] / s + row[1] + s * row[2]
    loop = _shaped(axis, kp, ki, frequency, shaping) * hold * motor * seen
    a, b, k = axis.rotor, axis.damping, axis.stiffness
    num, den = axis.plant()
    # (a s² + b s + k)·G/(1 + s L G) as (a s² + b s + k)/(1/G + s L): a rigid axis's 1/G
    # is J s² + b s + k, the isolation of the module docstring
    return (a * s**2 + b * s + k) / (np.polyval(den, s) / np.polyval(num, s) + s * loop)


def output_variance(frequency: np.ndarray, psd: np.ndarray, response: np.ndarray) -> float:
    """∫ S(f)·|T(f)|² df (trapezoid): the paper's eq. (7), S one-sided over [0, fs/2]."""
    return float(np.trapezoid(psd * np.abs(response) ** 2, frequency))
