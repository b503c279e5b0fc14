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
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy import signal

from gimbal_sim.filters import (
    ForwardLinearPredictor,
    FusionKalmanFilter,
    LowPassFilter,
    PassThrough,
)
from gimbal_sim.filters.kalman import FusionModel, steady_state_gain
from gimbal_sim.plant import GimbalPlant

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
    physics_dt : float or None
        h (s), MuJoCo's time step, a whole fraction T/n of the control period; None: h = T.
    motor_exact : bool
        The motor's lag is MuJoCo's ``filterexact`` (pole e^{−h/τ_m}); False: ``filter``,
        explicit Euler (pole 1 − h/τ_m).
    motor_early : bool
        ``actearly``: a step's torque is the lag's state after that step's update (the
        shipped model); False: before it (one physics step later).
    """

    inertia: float
    rotor: float
    damping: float
    stiffness: float
    motor_time_constant: float = 0.0
    dt: float = 1e-3
    physics_dt: float | None = None
    motor_exact: bool = True
    motor_early: bool = True

    @classmethod
    def of_plant(cls, plant: GimbalPlant, axis: str = "elevation", dt: float = 1e-3) -> AxisModel:
        """The constants of ``axis`` of a built plant (its MuJoCo model), control period ``dt``."""
        model = plant.model
        index = AXIS_INDEX[axis]
        joint = model.joint(_JOINTS[index])
        dof = joint.dofadr[0]
        motor = model.actuator(_MOTORS[index])
        return cls(
            inertia=float(plant.effective_inertia[index]),
            rotor=float(model.dof_armature[dof]),
            damping=float(model.dof_damping[dof]),
            stiffness=float(model.jnt_stiffness[joint.id]),
            motor_time_constant=float(motor.dynprm[0]),
            dt=dt,
            physics_dt=plant.timestep,
            motor_exact=int(motor.dyntype[0]) != int(mujoco.mjtDyn.mjDYN_FILTER),
            motor_early=bool(model.actuator_actearly[motor.id]),
        )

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
        """G_θ, G_ω, G_α (3, F): held torque command → angle, rate, angular acceleration at t_k.

        As MuJoCo steps it: the motor's lag is a discrete filter at the physics step h
        (``filterexact``: a_{n+1} = p a_n + (1 − p) u, p = e^{−h/τ_m}; the step's torque
        is a_{n+1} with ``actearly``, a_n without), the hinge J θ̈ + b θ̇ + k θ = torque
        is ZOH-sampled at h (``scipy.signal.cont2discrete``), and the command is held
        over the n = T/h physics steps of a tick. The angle and rate are the state at
        t_k; the acceleration is the one the tick's first physics step produces (what
        the plant reports beside the state it starts from). A continuous lag
        1/(τ_m s + 1) in place of the discrete one is off by 4 dB and 30° at 300 Hz on
        the shipped elevation axis (measured, ``tests/test_frf.py``).
        """
        j, b, k, tau = self.inertia, self.damping, self.stiffness, self.motor_time_constant
        h = self.dt if self.physics_dt is None else self.physics_dt
        steps = max(1, round(self.dt / h))
        hinge = (np.array([[0.0, 1.0], [-k / j, -b / j]]), np.array([[0.0], [1.0 / j]]))
        ad, bd, *_ = signal.cont2discrete((*hinge, np.eye(2), np.zeros((2, 1))), h, "zoh")
        pole = 0.0 if tau <= 0 else (np.exp(-h / tau) if self.motor_exact else 1.0 - h / tau)
        # state [θ, ω, a]: the torque of a step is early·(p a + (1 − p) u) + (1 − early)·a
        early = float(self.motor_early)
        torque_a = early * pole + (1.0 - early)
        torque_u = early * (1.0 - pole)
        a_step = np.block([[ad, bd * torque_a], [np.zeros((1, 2)), np.array([[pole]])]])
        b_step = np.vstack([bd * torque_u, [[1.0 - pole]]])
        a_tick = np.linalg.matrix_power(a_step, steps)
        b_tick = sum(np.linalg.matrix_power(a_step, i) @ b_step for i in range(steps))
        c = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-k / j, -b / j, torque_a / j]])
        d = np.array([0.0, 0.0, torque_u / j])
        zs = self.z(np.atleast_1d(frequency))
        out = np.empty((3, zs.size), dtype=complex)
        for i, zi in enumerate(zs):
            out[:, i] = c @ np.linalg.solve(zi * np.eye(3) - a_tick, b_tick)[:, 0] + d
        return out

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


def noise_to_output(
    axis: AxisModel, kp: float, ki: float, row: np.ndarray, frequency: np.ndarray
) -> np.ndarray:
    """ω/n of the discrete loop (module docstring) at ``frequency`` (Hz)."""
    g = axis.sampled(frequency)
    loop = axis.controller(kp, ki, frequency) / axis.z(frequency)
    return -g[1] * loop * row[1] / (1.0 + loop * np.sum(row * g, axis=0))


def isolation(
    axis: AxisModel, kp: float, ki: float, row: np.ndarray, frequency: np.ndarray
) -> np.ndarray:
    """ω/ω_c, line-of-sight over carrier rate (module docstring), at ``frequency`` (Hz)."""
    s = 2j * np.pi * np.asarray(frequency)
    t = axis.dt
    hold = (1.0 - np.exp(-s * t)) / (s * t)
    motor = 1.0 / (axis.motor_time_constant * s + 1.0)
    seen = row[0] / s + row[1] + s * row[2]
    loop = axis.controller(kp, ki, frequency) / axis.z(frequency) * hold * motor * seen
    j, a, b, k = axis.inertia, axis.rotor, axis.damping, axis.stiffness
    return (a * s**2 + b * s + k) / (j * s**2 + b * s + k + s * loop)


def output_variance(frequency: np.ndarray, psd: np.ndarray, response: np.ndarray) -> float:
    """∫ S(f)·|T(f)|² df (trapezoid): the paper's eq. (7), S one-sided over [0, fs/2]."""
    return float(np.trapezoid(psd * np.abs(response) ** 2, frequency))


def plant_response(axis: AxisModel, frequency: np.ndarray) -> np.ndarray:
    """P(z) = G_ω(z)·z⁻¹: the torque command of tick k (N·m) → the rate (rad/s) the loop
    samples, at ``frequency`` (Hz).

    The command computed at t_k is held over [t_{k+1}, t_{k+2}) (module docstring), hence
    the delay on top of the ZOH-sampled G_ω of :meth:`AxisModel.sampled`.
    """
    return axis.sampled(frequency)[1] / axis.z(frequency)


def open_loop(
    axis: AxisModel, kp: float, ki: float, row: np.ndarray, frequency: np.ndarray
) -> np.ndarray:
    """L = C z⁻¹ (H_θ G_θ + H_ω G_ω + H_α G_α), the loop broken at the controller output
    (the denominator of :func:`noise_to_output` is 1 + L), at ``frequency`` (Hz)."""
    g = axis.sampled(frequency)
    return axis.controller(kp, ki, frequency) / axis.z(frequency) * np.sum(row * g, axis=0)


def command_response(
    axis: AxisModel, kp: float, ki: float, row: np.ndarray, frequency: np.ndarray
) -> np.ndarray:
    """T = C·P/(1 + L), rate command → rate (the command enters the error unfiltered)."""
    loop = open_loop(axis, kp, ki, row, frequency)
    return axis.controller(kp, ki, frequency) * plant_response(axis, frequency) / (1.0 + loop)
