"""The gain sequence of a linear time-invariant model, built once and shared.

The covariance and gain of a fixed linear model do not depend on the data.
:class:`GainSchedule` computes the exact sequence K_k once for all batch
elements (Joseph-form update, :func:`riccati_step`, lazily, as the oldest
element ages) and stores it as a piecewise-linear table whose interpolation
error is bounded by ``tolerance``·max|K_∞| entrywise; once K_k is within half
that of the steady-state gain K_∞ (discrete algebraic Riccati equation,
:func:`steady_state_gain`), it is frozen. Each batch element has an age
(ticks since its reset) and uses K_age.

A schedule depends on the model and the tolerance alone, so filters of one
model can share one: a :class:`ScheduleCache` hands out the schedule of a
model, building it on first use. :data:`SHARED_SCHEDULES` is the cache a
:class:`~gimbal_sim.filters.kalman.FusionKalmanFilter` uses unless it is given
its own.
"""

from __future__ import annotations

import math
import sys
from typing import NamedTuple, Protocol

import numpy as np
import scipy.linalg

from gimbal_sim.kernels import kernel
from gimbal_sim.validation import require_int

_CHUNK = (64, 4096)
"""Gain-schedule ages computed per extension: as many as are built, within these bounds."""

DEFAULT_CACHE_SIZE = 8
"""Schedules a :class:`ScheduleCache` keeps unless told otherwise."""


class LinearModel(Protocol):
    """What a schedule needs of a model: x_{k+1} = A x_k + w_k, z_k = C x_k + v_k.

    Q = cov(w), R = cov(v), P0 the covariance of the prior at age 0.
    """

    A: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P0: np.ndarray


def riccati_step(
    a: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One tick of the covariance recursion: gain K_k and posterior P_k from P_{k−1}.

    .. math::

        P^- = A P A^\\top + Q,\\quad S = C P^- C^\\top + R,\\quad K = P^- C^\\top S^{-1},

        P_k = (I - KC)\\,P^-\\,(I - KC)^\\top + K R K^\\top \\quad\\text{(Joseph form)},

    symmetrized as (P + Pᵀ)/2 against rounding.
    """
    prior = a @ p @ a.T + q
    s = c @ prior @ c.T + r
    gain = np.linalg.solve(s, c @ prior).T
    i_kc = -gain @ c
    i_kc.flat[:: a.shape[0] + 1] += 1.0
    post = i_kc @ prior @ i_kc.T + gain @ r @ gain.T
    return gain, 0.5 * (post + post.T)


def steady_state_gain(
    a: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(K_∞, prior P_∞) from the discrete algebraic Riccati equation, or None if it has none."""
    try:
        prior = scipy.linalg.solve_discrete_are(a.T, c.T, q, r)
    except (ValueError, np.linalg.LinAlgError):
        return None
    gain = np.linalg.solve(c @ prior @ c.T + r, c @ prior).T
    return gain, prior


NEVER = np.iinfo(np.int64).max
"""``GainTable.frozen_age`` of a schedule not frozen yet, and ``built_through`` of a
frozen one: an age no gimbal reaches."""


class GainTable(NamedTuple):
    """A :class:`GainSchedule`'s knots as the kernels read them (live until it grows).

    The gain of age k ≥ 0 is that of knot j, the last with ``ages[j] ≤ k``:
    ``knots[j, 0] + (k − ages[j])·knots[j, 1]``, or ``frozen_gain`` from
    ``frozen_age`` on; valid for k ≤ ``built_through``.
    """

    ages: np.ndarray
    """(capacity,) int64, the knots' ages; the first ``count`` are used."""
    knots: np.ndarray
    """(capacity, 2, n, m) each knot's gain and its slope per age."""
    count: int
    built_through: int
    frozen_age: int
    frozen_gain: np.ndarray
    """(n, m) K∞ (zeros before the freeze)."""


@kernel(inline=True)
def gain_knot(table, age):
    """The knot whose segment holds ``age`` (bisect_right − 1), or −1 from the freeze on."""
    if age >= table.frozen_age:
        return -1
    low, high = 0, table.count
    while low < high:
        middle = (low + high) // 2
        if table.ages[middle] <= age:
            low = middle + 1
        else:
            high = middle
    return low - 1


@kernel(inline=True)
def gain_entry(table, knot, age, j, k):
    """Entry (j, k) of the gain of ``age`` in the segment of ``knot`` (:func:`gain_knot`)."""
    if knot < 0:
        return table.frozen_gain[j, k]
    return table.knots[knot, 0, j, k] + (age - table.ages[knot]) * table.knots[knot, 1, j, k]


@kernel(allocates=False)
def gains_at(table, ages, out):
    """The gain (n, m) of each of ``ages`` (B,) into ``out`` (B, n, m)."""
    for i in range(ages.size):
        knot = gain_knot(table, ages[i])
        for j in range(out.shape[1]):
            for k in range(out.shape[2]):
                out[i, j, k] = gain_entry(table, knot, ages[i], j, k)


class GainSchedule:
    """The data-independent gain sequence K_0, K_1, … of one model, shared by a batch.

    Built lazily: :meth:`ensure` extends the exact recursion (:func:`riccati_step`
    from P0) as the oldest batch element ages, each extension doubling the
    ages built (64 at first, at most 4096 at a time), so the cost is one
    covariance step per tick of the oldest element, whatever the batch size,
    until the freeze. The sequence is stored as knots of a piecewise-linear
    function of the age: a segment [a, e] is closed when the bound M·(e − a)²/8
    on its interpolation error (M the largest second difference of K inside
    it, entrywise; the discrete maximum principle) would exceed
    ε = ``tolerance``·max|K_∞|, so every gain handed out is within ε of the
    exact K_age entrywise; in the fast transient every age is a knot. At the
    end of an extension that reached age k, if max|K_k − K_∞| ≤ ε/2 (or
    K_k = K_{k−1} exactly), the gain is frozen: ages > k use K_∞ (or K_k).
    That they stay within ε of the exact gains assumes the remaining error
    keeps shrinking, as it does near K_∞, where it evolves as F^j δP (F^j)ᵀ
    with F = (I − K_∞C)A stable.

    Memory is 2·n·m floats per knot (a few thousand knots for 10⁵ ages at
    ε = 1e-9·max|K_∞|); time about 20 µs per age.

    Attributes
    ----------
    frozen_age : int or None
        The age from which the gain is frozen (None: not reached yet).
    frozen_gain : ndarray or None
    steady_gain, steady_prior : ndarray or None
        K_∞ and the prior P_∞ from the DARE (None where the model has none).
    """

    def __init__(
        self,
        a: np.ndarray,
        c: np.ndarray,
        q: np.ndarray,
        r: np.ndarray,
        p0: np.ndarray,
        tolerance: float,
    ) -> None:
        self._model = (a, c, q, r)
        steady = steady_state_gain(a, c, q, r)
        self.steady_gain, self.steady_prior = steady if steady is not None else (None, None)
        self.tolerance = tolerance
        self._p = p0.copy()
        self._next = 0
        n, m = a.shape[0], c.shape[0]
        self._ages = np.zeros(64, dtype=np.int64)
        self._knots = np.zeros((64, 2, n, m))  # [knot, (gain, slope per age), n, m]
        self._count = 0
        self._abs_tol = math.nan
        self._start = 0  # age where the open segment starts
        self._prev: np.ndarray | None = None
        self._diff: np.ndarray | None = None
        self._curvature = 0.0
        self.frozen_age: int | None = None
        self.frozen_gain: np.ndarray | None = None
        self._table: GainTable | None = None
        self.ensure(0)

    @property
    def built_through(self) -> float:
        """The largest age whose gain is available (inf once frozen)."""
        return math.inf if self.frozen_age is not None else self._next - 1

    @property
    def knots(self) -> int:
        """Number of stored knots (memory: 2·n·m floats each)."""
        return self._count

    def ensure(self, age: int) -> None:
        """Extend the schedule until the gain of ``age`` is available."""
        while self.frozen_age is None and self._next - 1 < age:
            self._extend(min(max(self._next, _CHUNK[0]), _CHUNK[1]))

    def table(self) -> GainTable:
        """The knots as the kernels read them (:class:`GainTable`): the same object until
        the schedule grows (:meth:`ensure`)."""
        if self._table is not None:
            return self._table
        frozen = self.frozen_age is not None
        zero = self._knots[0, 0] * 0.0
        self._table = GainTable(
            ages=self._ages,
            knots=self._knots,
            count=self._count,
            built_through=NEVER if frozen else self._next - 1,
            frozen_age=self.frozen_age if frozen else NEVER,
            frozen_gain=np.ascontiguousarray(self.frozen_gain if frozen else zero),
        )
        return self._table

    def gains(self, ages: np.ndarray) -> np.ndarray:
        """K for each age, (B, n, m) (:class:`GainTable`); call :meth:`ensure` (ages.max())
        first."""
        ages = np.ascontiguousarray(ages, dtype=np.int64).reshape(-1)
        out = np.empty((ages.size, *self._knots.shape[2:]))
        gains_at(self.table(), ages, out)
        return out

    def gain(self, age: int) -> np.ndarray:
        """K of one age, (n, m), as :meth:`gains`."""
        return self.gains(np.array([age]))[0]

    def _add_knot(self, age: int, gain: np.ndarray) -> None:
        if self._count == self._ages.size:
            grow = self._ages.size
            self._ages = np.concatenate([self._ages, np.zeros(grow, dtype=np.int64)])
            self._knots = np.concatenate([self._knots, np.zeros_like(self._knots)])
        if self._count:
            last = self._count - 1
            self._knots[last, 1] = (gain - self._knots[last, 0]) / (age - self._ages[last])
        self._ages[self._count] = age
        self._knots[self._count] = (gain, 0.0 * gain)
        self._count += 1

    def _close_at(self, age: int, gain: np.ndarray) -> None:
        """End the open segment at ``age`` and start the next one there."""
        if age > self._ages[self._count - 1]:
            self._add_knot(age, gain)
        self._start = age
        self._curvature = 0.0

    def _extend(self, ticks: int) -> None:
        self._table = None
        a, c, q, r = self._model
        first, last = self._next, self._next + ticks - 1
        p = self._p
        if first == 0:
            gain, p = riccati_step(a, c, q, r, p)
            scale = np.abs(self.steady_gain if self.steady_gain is not None else gain).max()
            self._abs_tol = self.tolerance * scale
            self._add_knot(0, gain)
            self._start, self._prev, self._diff = 0, gain, None
            first = 1
        start, prev, prev_diff, curvature = self._start, self._prev, self._diff, self._curvature
        bound = 8.0 * self._abs_tol
        for k in range(first, last + 1):
            gain, p = riccati_step(a, c, q, r, p)
            diff = gain - prev
            if k - 1 > start:
                # second difference at k − 1, inside the segment [start, k]
                curvature = max(curvature, float(np.abs(diff - prev_diff).max()))
                if curvature * (k - start) ** 2 > bound:
                    self._add_knot(k - 1, prev)
                    start, curvature = k - 1, 0.0
            prev, prev_diff = gain, diff
        self._p, self._prev, self._diff, self._next = p, prev, prev_diff, last + 1
        self._start, self._curvature = start, curvature
        self._close_at(last, prev)
        steady = self.steady_gain
        if steady is not None and np.abs(prev - steady).max() <= 0.5 * self._abs_tol:
            self._freeze(last + 1, steady)
        elif prev_diff is not None and not prev_diff.any():
            self._freeze(last + 1, prev)

    def _freeze(self, age: int, gain: np.ndarray) -> None:
        self._add_knot(age, gain)
        self.frozen_age = age
        self.frozen_gain = gain
        self._next = age + 1


class ScheduleCache:
    """Gain schedules by model: every filter that gets its schedule here shares it.

    Building a schedule costs about 20 µs per age until it freezes (10⁴ ages
    and more), paid once per cache instead of once per filter. Two requests are
    for the same schedule when the models' A, C, Q, R, P0 and the tolerances
    are bit-identical. The cache keeps the ``size`` schedules asked for last;
    a new one evicts the least recently asked for (filters holding it keep
    it).

    Parameters
    ----------
    size : int
        Schedules kept, ≥ 1 (:data:`DEFAULT_CACHE_SIZE` by default).
    """

    def __init__(self, size: int = DEFAULT_CACHE_SIZE) -> None:
        self.size = require_int("size", size, 1, sys.maxsize)
        self._schedules: dict[bytes, GainSchedule] = {}

    def get(self, model: LinearModel, tolerance: float) -> GainSchedule:
        """The schedule of ``model`` at ``tolerance``: the cached one, else a new one."""
        key = (
            b"".join(
                np.ascontiguousarray(x).tobytes()
                for x in (model.A, model.C, model.Q, model.R, model.P0)
            )
            + np.float64(tolerance).tobytes()
        )
        schedule = self._schedules.pop(key, None)
        if schedule is None:
            schedule = GainSchedule(model.A, model.C, model.Q, model.R, model.P0, tolerance)
            if len(self._schedules) >= self.size:
                self._schedules.pop(next(iter(self._schedules)))
        # re-inserted last: the dict's order is the order of use, oldest first
        self._schedules[key] = schedule
        return schedule


SHARED_SCHEDULES = ScheduleCache()
"""The cache of every :class:`~gimbal_sim.filters.kalman.FusionKalmanFilter` built without one.

Filters of the same model in a process share one schedule through it.
"""
