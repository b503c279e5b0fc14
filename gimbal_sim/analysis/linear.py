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
k_s and damping c_s (:mod:`gimbal_sim.plant.compliance`), the torque reaches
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

import mujoco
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
from gimbal_sim.plant.compliance import mode_dofs, two_inertias
from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.plant.model import MOTORS
from gimbal_sim.signals import NOMINAL_GEOMETRY

AXIS_INDEX = {"azimuth": 0, "elevation": 1}
GRAVITY = NOMINAL_GEOMETRY.gravity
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
    motor_time_constant : float
        τ_m (s), the motor's electrical lag (used by the sampled-loop responses).
    dt : float
        T (s), the control period (used by the sampled-loop responses).
    load_inertia : float
        J_l (kg·m²), the load side of a structural mode (part of J); 0 for a
        rigid axis.
    mode_stiffness, mode_damping : float
        k_s (N·m/rad) and c_s (N·m·s/rad) of the mode's compliant joint.
    physics_dt : float or None
        h (s), MuJoCo's time step, a whole fraction T/n of the control period; None: h = T.
    motor_exact : bool
        The motor's lag is MuJoCo's ``filterexact`` (pole e^{−h/τ_m}); False: ``filter``,
        explicit Euler (pole 1 − h/τ_m).
    motor_early : bool
        ``actearly``: a step's torque is the lag's state after that step's update (the
        shipped model); False: before it (one physics step later).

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
        mode = {}
        mode_dof = mode_dofs(model)[index]
        if mode_dof >= 0:
            mode = {
                "load_inertia": two_inertias(model, index)[1],
                "mode_stiffness": float(model.jnt_stiffness[model.dof_jntid[mode_dof]]),
                "mode_damping": float(model.dof_damping[mode_dof]),
            }
        motor = model.actuator(MOTORS[index])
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
        """G_θ, G_ω, G_α (3, F): held torque command → angle, rate, angular acceleration at t_k.

        As MuJoCo steps it: the motor's lag is a discrete filter at the physics step h
        (``filterexact``: a_{n+1} = p a_n + (1 − p) u, p = e^{−h/τ_m}; the step's torque
        is a_{n+1} with ``actearly``, a_n without), the axis's mechanics (:meth:`mechanics`:
        the hinge J θ̈ + b θ̇ + k θ = torque, or the two-inertia system of a structural
        mode, whose load side is sensed) are ZOH-sampled at h
        (``scipy.signal.cont2discrete``), and the command is held over the n = T/h
        physics steps of a tick. The angle and rate are the state at t_k; the
        acceleration is the one the tick's first physics step produces (what the plant
        reports beside the state it starts from). A continuous lag 1/(τ_m s + 1) in place
        of the discrete one is off by 4 dB and 30° at 300 Hz on the shipped elevation
        axis (measured, ``tests/analysis/test_frf.py``).
        """
        tau = self.motor_time_constant
        h = self.dt if self.physics_dt is None else self.physics_dt
        steps = max(1, round(self.dt / h))
        a_c, b_c, (angle, rate) = self.mechanics()
        n = a_c.shape[0]
        ad, bd, *_ = signal.cont2discrete((a_c, b_c, np.eye(n), np.zeros((n, 1))), h, "zoh")
        pole = 0.0 if tau <= 0 else (np.exp(-h / tau) if self.motor_exact else 1.0 - h / tau)
        # state [x, a]: the torque of a step is early·(p a + (1 − p) u) + (1 − early)·a
        early = float(self.motor_early)
        torque_a = early * pole + (1.0 - early)
        torque_u = early * (1.0 - pole)
        a_step = np.block([[ad, bd * torque_a], [np.zeros((1, n)), np.array([[pole]])]])
        b_step = np.vstack([bd * torque_u, [[1.0 - pole]]])
        a_tick = np.linalg.matrix_power(a_step, steps)
        b_tick = sum(np.linalg.matrix_power(a_step, i) @ b_step for i in range(steps))
        c = np.zeros((3, n + 1))
        c[0, angle] = c[1, rate] = 1.0
        c[2, :n], c[2, n] = a_c[rate], b_c[rate, 0] * torque_a
        d = np.array([0.0, 0.0, b_c[rate, 0] * torque_u])
        zs = self.z(np.atleast_1d(frequency))
        out = np.empty((3, zs.size), dtype=complex)
        for i, zi in enumerate(zs):
            out[:, i] = c @ np.linalg.solve(zi * np.eye(n + 1) - a_tick, b_tick)[:, 0] + d
        return out

    def mechanics(self, side: str = "load") -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """Continuous state space (A, B) of the axis, torque in, and where ``side``'s angle
        and rate are in its state.

        Rigid: x = [θ, ω]. With a structural mode, x = [θ_m, ω_m, θ_l, ω_l]:
        J_m θ̈_m + b θ̇_m + k θ_m + c_s(θ̇_m − θ̇_l) + k_s(θ_m − θ_l) = τ and
        J_l θ̈_l + c_s(θ̇_l − θ̇_m) + k_s(θ_l − θ_m) = 0, J_m = J − J_l (the polynomials
        of :meth:`plant`); ``side`` ``"load"`` (gyro) or ``"motor"`` (encoder).
        """
        j, b, k = self.inertia, self.damping, self.stiffness
        if side not in ("load", "motor"):
            raise ValueError(f"side = {side!r}; allowed: 'load', 'motor'")
        if not self.compliant:
            return np.array([[0.0, 1.0], [-k / j, -b / j]]), np.array([[0.0], [1.0 / j]]), (0, 1)
        jl, ks, cs = self.load_inertia, self.mode_stiffness, self.mode_damping
        jm = j - jl
        a = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [-(k + ks) / jm, -(b + cs) / jm, ks / jm, cs / jm],
                [0.0, 0.0, 0.0, 1.0],
                [ks / jl, cs / jl, -ks / jl, -cs / jl],
            ]
        )
        return a, np.array([[0.0], [1.0 / jm], [0.0], [0.0]]), (2, 3) if side == "load" else (0, 1)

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


def kalman_row(
    model: FusionModel,
    axis: int,
    frequency: np.ndarray,
    dt: float,
    gain: np.ndarray | None = None,
) -> np.ndarray:
    """H row (3, F) of the fusion Kalman filter at its steady-state gain K∞ (or ``gain``).

    x̂_k = F x̂_{k−1} + K∞ z_k with F = (I − K∞C)A, so the rate estimate is
    e_ωᵀ z(zI − F)⁻¹K∞ Z(z). Columns of the measurements the axis lacks are 0.
    A filter whose drift states are nearly constants reaches K∞ only after
    many ticks (its drift gains fall like 1/k): a run of a few seconds is
    described by the gain of its age, passed as ``gain`` (n×m).
    """
    if gain is None:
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
    *,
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
    *,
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
    *,
    shaping: np.ndarray | None = None,
    angle_lever: float = 0.0,
) -> np.ndarray:
    """ω/ω_c, line-of-sight over carrier rate (module docstring), at ``frequency`` (Hz).

    ``angle_lever`` ℓ (m): the pair's common mode also reads the carrier's
    tangential acceleration ℓ·α_c, so θ_acc = θ − (ℓ/g)·s·ω_c; through the
    filter's angle column H_θ and the controller this adds
    s·C z⁻¹·hold·motor·H_θ·(ℓ/g)·s to the numerator (0: the route left out).
    """
    s = 2j * np.pi * np.asarray(frequency)
    t = axis.dt
    hold = (1.0 - np.exp(-s * t)) / (s * t)
    motor = 1.0 / (axis.motor_time_constant * s + 1.0)
    drive = _shaped(axis, kp, ki, frequency, shaping) * hold * motor
    seen = row[0] / s + row[1] + s * row[2]
    carrier = s * drive * row[0] * (angle_lever / GRAVITY) * s
    a, b, k = axis.rotor, axis.damping, axis.stiffness
    num, den = axis.plant()
    # (a s² + b s + k)·G/(1 + s L G) as (a s² + b s + k)/(1/G + s L): a rigid axis's 1/G
    # is J s² + b s + k, the isolation of the module docstring
    return (a * s**2 + b * s + k + carrier) / (
        np.polyval(den, s) / np.polyval(num, s) + s * drive * seen
    )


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


def command_response(
    axis: AxisModel,
    kp: float,
    ki: float,
    row: np.ndarray,
    frequency: np.ndarray,
    *,
    shaping: np.ndarray | None = None,
) -> np.ndarray:
    """T = C·S·P/(1 + L), rate command → rate (the command enters the error unfiltered)."""
    loop = open_loop(axis, kp, ki, row, frequency, shaping=shaping)
    return _shaped(axis, kp, ki, frequency, shaping) * axis.sampled(frequency)[1] / (1.0 + loop)
