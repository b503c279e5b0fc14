"""The discrete model of both axes, and the paper's stability conditions as rank checks.

Model
-----
Per axis, with the full state x = [θ, ω, b_ω, α, b_α] and measurement z =
[θ_acc, ω_gyro, α_acc] (:data:`~gimbal_sim.filters.kalman.spec.STATES`,
:data:`~gimbal_sim.filters.kalman.spec.MEASUREMENTS`) and sample time T,

.. math::

    x_{k+1} = A x_k + D w_k,\\qquad z_k = C x_k + v_k,

    A = \\begin{bmatrix} 1 & T & 0 & T^2/2 & 0\\\\ 0 & 1 & 0 & T & 0\\\\
        0 & 0 & 1 & 0 & 0\\\\ 0 & 0 & 0 & 1 & 0\\\\ 0 & 0 & 0 & 0 & 1\\end{bmatrix},\\quad
    C = \\begin{bmatrix} 1 & 0 & 0 & 0 & 0\\\\ 0 & 1 & 1 & 0 & 0\\\\
        0 & 0 & 0 & 1 & 1\\end{bmatrix},\\quad
    D = \\begin{bmatrix} T^3/6 & 0 & 0\\\\ T^2/2 & 0 & 0\\\\ 0 & 1 & 0\\\\
        T & 0 & 0\\\\ 0 & 0 & 1\\end{bmatrix},

w = [j, Δb_ω, Δb_α] (a piecewise-constant angular jerk over the tick and the
two drift increments), W = cov(w) = diag(S_j/T, q_ω T, q_α T), Q = D W Dᵀ,
R = cov(v) = diag(σ_θ², σ_g², σ_α²); the noise levels come from
:func:`~gimbal_sim.filters.kalman.noise.noise_levels`.

Each axis serves a chosen subset of states and measurements; the filter state
is the block-diagonal union of the two axes (azimuth block first). On the
azimuth axis gravity gives no angle, so the default azimuth model is
[ω, α, b_α] with z = [ω_gyro, α_acc]: there the gyro drift cannot be told from
the rate (only ω + b_ω reaches the measurements) and is left in the rate.

Stability
---------
:func:`fusion_model` checks the paper's stability conditions by rank: (A, D')
controllable, D' the columns of D with nonzero noise, and (A, C) observable,
each axis separately, on the model in units of the sample time (state k of
time order m scaled by T^m), where the matrices are T-free and the rank is
well conditioned. A model that fails is refused, naming the states that
cannot be estimated (or receive no noise) and the combination that the
measurements do not see, unless ``allow_unobservable`` / ``allow_uncontrollable``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from gimbal_sim.filters.kalman.noise import NoiseLevels, noise_levels
from gimbal_sim.filters.kalman.spec import MEASUREMENTS, STATES, FusionKalmanSpec
from gimbal_sim.signals import AXES, SensorGeometry
from gimbal_sim.validation import SpecError

CANDIDATE_ROW = {(a, n): 2 * MEASUREMENTS.index(n) + a for a in range(2) for n in MEASUREMENTS}
"""Row of each (axis, measurement) in the candidate z = [θ_acc, ω_gyro, α_acc] (each az, el).

The model's measurement rows keep this order, the one in which
:class:`~gimbal_sim.filters.kalman.filter.FusionLayout` assembles z, so that
z is a slice in the default set-up.
"""


def axis_matrices(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's full per-axis A (5×5), C (3×5) and noise input D (5×3) at sample time ``dt``."""
    t = dt
    a = np.array(
        [
            [1, t, 0, t * t / 2, 0],
            [0, 1, 0, t, 0],
            [0, 0, 1, 0, 0],
            [0, 0, 0, 1, 0],
            [0, 0, 0, 0, 1],
        ],
        dtype=float,
    )
    c = np.array([[1, 0, 0, 0, 0], [0, 1, 1, 0, 0], [0, 0, 0, 1, 1]], dtype=float)
    d = np.array(
        [[t**3 / 6, 0, 0], [t * t / 2, 0, 0], [0, 1, 0], [t, 0, 0], [0, 0, 1]], dtype=float
    )
    return a, c, d


def observability_matrix(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """[C; CA; …; CA^{n−1}]."""
    blocks = [c]
    for _ in range(a.shape[0] - 1):
        blocks.append(blocks[-1] @ a)
    return np.vstack(blocks)


def controllability_matrix(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """[D, AD, …, A^{n−1}D]."""
    return observability_matrix(a.T, d.T).T


def _describe(vector: np.ndarray, names: tuple[str, ...]) -> str:
    v = vector / np.abs(vector).max()
    terms = [f"{c:+.3g}·{n}" for c, n in zip(v, names, strict=True) if abs(c) > 1e-9]
    return " ".join(terms)


def _rank_check(
    axis: str,
    names: tuple[str, ...],
    a: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    measurements: tuple[str, ...],
    spec: FusionKalmanSpec,
) -> None:
    """Refuse an axis model that is not observable or not controllable (see the module doc)."""
    n = a.shape[0]
    obs = observability_matrix(a, c)
    rank = np.linalg.matrix_rank(obs)
    if rank < n and not spec.allow_unobservable:
        lost = [
            name
            for i, name in enumerate(names)
            if np.linalg.matrix_rank(np.vstack([obs, np.eye(n)[i]])) > rank
        ]
        blind = scipy.linalg.null_space(obs)
        combos = "; ".join(_describe(v, names) for v in blind.T)
        raise SpecError(
            f"{axis}: the state(s) {', '.join(lost)} cannot be estimated from the measurements "
            f"{', '.join(measurements)}: (A, C) has observability rank {rank} < {n}, the "
            f"measurements do not change along the direction(s) {combos}. Drop the state(s), "
            "add a measurement that separates them (on elevation: 'angle'), or set "
            "allow_unobservable = true"
        )
    ctrl = controllability_matrix(a, d)
    rank = np.linalg.matrix_rank(ctrl) if d.size else 0
    if rank < n and not spec.allow_uncontrollable:
        reach = ctrl if d.size else np.zeros((n, 1))
        lost = [
            name
            for i, name in enumerate(names)
            if np.linalg.matrix_rank(np.hstack([reach, np.eye(n)[:, [i]]])) > rank
        ]
        raise SpecError(
            f"{axis}: the state(s) {', '.join(lost)} receive no process noise ((A, D) has "
            f"controllability rank {rank} < {n}): their gain decays to 0 and the filter stops "
            "learning them. Give the drift noise (gyro_drift_noise, accel_drift_noise, a "
            "sensor with bias_instability or a random walk), a nonzero angular_jerk_noise, "
            "or set allow_uncontrollable = true"
        )


@dataclass(frozen=True, eq=False)
class FusionModel:
    """The discrete model of both axes, block-diagonal (azimuth block first).

    Attributes
    ----------
    A, C, D : ndarray
        Transition (n×n), measurement (m×n) and noise input (n×p) matrices.
    W : ndarray, shape (p,)
        Variances of the noise inputs w.
    Q, R : ndarray
        Process noise D·diag(W)·Dᵀ (n×n) and measurement noise (m×m) covariances.
    x0, P0 : ndarray
        Prior mean (n,) and covariance (n×n) at reset.
    states, measurements : tuple of (axis, name)
        What each state and each measurement row is.
    noise : NoiseLevels
    """

    A: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    states: tuple[tuple[int, str], ...]
    measurements: tuple[tuple[int, str], ...]
    noise: NoiseLevels = field(repr=False)

    def filterpy_filter(self) -> Any:
        """A ``filterpy.kalman.KalmanFilter`` set up with this model (F = A, H = C)."""
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=self.A.shape[0], dim_z=self.C.shape[0])
        kf.F, kf.H, kf.Q, kf.R = self.A.copy(), self.C.copy(), self.Q.copy(), self.R.copy()
        kf.x, kf.P = self.x0[:, None].copy(), self.P0.copy()
        return kf


def fusion_model(
    spec: FusionKalmanSpec,
    dt: float,
    geometry: SensorGeometry,
    gyro: Any = None,
    accelerometer: Any = None,
) -> FusionModel:
    """Build and check the model of both axes (see the module doc; noise: :mod:`.noise`)."""
    noise = noise_levels(spec, dt, geometry, gyro, accelerometer)
    full, unit = axis_matrices(dt), axis_matrices(1.0)
    blocks = []
    states: list[tuple[int, str]] = []
    rows: list[tuple[int, str]] = []
    for axis in range(2):
        block, names = _axis_block(spec, noise, axis, dt, full, unit)
        blocks.append(block)
        states += [(axis, n) for n in names]
        rows += [(axis, n) for n in spec.measurements(axis)]
    a = scipy.linalg.block_diag(*(b[0] for b in blocks))
    c = scipy.linalg.block_diag(*(b[1] for b in blocks))
    d = scipy.linalg.block_diag(*(b[2] for b in blocks))
    if d.size == 0:
        d = np.zeros((a.shape[0], 0))
    w = np.concatenate([b[3] for b in blocks])
    order = sorted(range(len(rows)), key=lambda i: CANDIDATE_ROW[rows[i]])
    r = scipy.linalg.block_diag(*(b[4] for b in blocks))
    return FusionModel(
        A=a,
        C=c[order],
        D=d,
        W=w,
        Q=(d * w) @ d.T,
        R=r[np.ix_(order, order)],
        x0=np.zeros(a.shape[0]),
        P0=np.diag(np.concatenate([b[5] for b in blocks])),
        states=tuple(states),
        measurements=tuple(rows[i] for i in order),
        noise=noise,
    )


def _axis_block(
    spec: FusionKalmanSpec,
    noise: NoiseLevels,
    axis: int,
    dt: float,
    full: tuple[np.ndarray, np.ndarray, np.ndarray],
    unit: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[tuple[np.ndarray, ...], tuple[str, ...]]:
    """Axis ``axis``'s block of the model, (A, C, D, W, R, P0 diagonal), cut from the full
    matrices ``full`` (at ``dt``) to the spec's states and measurements, and its state
    names; a SpecError for a measurement of no kept state, a noise that is not positive or
    a model that fails the rank checks (on ``unit``, the matrices at T = 1)."""
    full_a, full_c, full_d = full
    s = [STATES.index(n) for n in spec.states(axis)]
    m = [MEASUREMENTS.index(n) for n in spec.measurements(axis)]
    names = tuple(STATES[i] for i in s)
    c_axis = full_c[np.ix_(m, s)]
    for row, meas in zip(c_axis, spec.measurements(axis), strict=True):
        if not row.any():
            raise SpecError(
                f"{AXES[axis]}_measurements includes {meas!r}, but none of the states it "
                f"measures is in {AXES[axis]}_states = {list(names)}"
            )
    w_full = np.array(
        [
            noise.angular_jerk**2 / dt,
            noise.gyro_drift[axis] ** 2 * dt,
            noise.accel_drift[axis] ** 2 * dt,
        ]
    )
    d_axis = full_d[s]
    keep = [j for j in range(3) if d_axis[:, j].any() and w_full[j] > 0]
    r_full = np.array([noise.angle[axis], noise.gyro[axis], noise.angular_acceleration[axis]])[m]
    for value, meas in zip(r_full, spec.measurements(axis), strict=True):
        if not value > 0:
            raise SpecError(
                f"{AXES[axis]}: the noise of the {meas!r} measurement is {float(value)!r}; "
                "R must be positive definite (give a std > 0 or a sensor spec with a "
                "white-noise term)"
            )
    p0 = np.array(
        [
            spec.initial_angle_std,
            spec.initial_rate_std,
            noise.initial_gyro_drift[axis],
            spec.initial_angular_acceleration_std,
            noise.initial_accel_drift[axis],
        ]
    )[s]
    # rank checks on the T-free model: x̃ = diag(T^order)·x
    full_a_unit, full_c_unit, full_d_unit = unit
    _rank_check(
        AXES[axis],
        names,
        full_a_unit[np.ix_(s, s)],
        full_c_unit[np.ix_(m, s)],
        full_d_unit[s][:, keep],
        spec.measurements(axis),
        spec,
    )
    block = (
        full_a[np.ix_(s, s)],
        c_axis,
        d_axis[:, keep],
        w_full[keep],
        np.diag(r_full**2),
        p0**2,
    )
    return block, names
