"""Forward linear prediction of the gyro rate: an adaptive (N)LMS predictor, as in the paper."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gimbal_sim.filters.base import FilterBase, check_on_nonfinite, register_row_kernels
from gimbal_sim.filters.passthrough import pass_through_measure
from gimbal_sim.kernels import NONFINITE_MEASUREMENT, OK, kernel
from gimbal_sim.validation import (
    SpecError,
    require_choice,
    require_int,
    require_nonnegative,
    require_positive,
    require_range,
)

VARIANTS = ("nlms", "lms")
INITIAL_WEIGHTS = ("average", "zero")
DEFAULT_ORDER = 64
DEFAULT_STEP_SIZE = 0.002


@dataclass(frozen=True)
class ForwardLinearPredictorSpec:
    """Configuration of :class:`ForwardLinearPredictor`.

    Attributes
    ----------
    order : int
        K, the number of past samples the prediction uses, 1 … 4096.
    step_size : float
        μ. NLMS: dimensionless, stable for 0 < μ < 2. LMS: in (rad/s)⁻², stable
        for 0 < μ < 2/(K·input_bound²) (see below).
    variant : {"nlms", "lms"}
        Normalized LMS (the default; the step does not depend on the signal's
        scale) or plain LMS (the paper's).
    regularization : float
        ε ≥ 0 added to the NLMS normalization ‖u‖², (rad/s)², so that an input
        at rest does not divide by zero. NLMS weighs each sample by
        1/(ε + ‖u‖²); for small K the rare samples with ‖u‖² ≈ 0 then scatter
        the weights, and an ε near the typical tap power steadies them.
    input_bound : float
        LMS only: the largest rate magnitude the predictor accepts (rad/s),
        the gyro's range. ‖u‖² ≤ K·input_bound² then bounds μ‖u‖² < 2, the
        condition for every LMS update to reduce its own a-posteriori error;
        a sample beyond the bound is treated like a non-finite one.
    initial_weights : {"average", "zero"}
        w₀ = 1/K for every tap (a moving average, the best unbiased predictor
        of a constant in white noise) or 0.
    on_nonfinite : {"skip", "raise"}
        See :mod:`gimbal_sim.filters.base`.
    """

    order: int = DEFAULT_ORDER
    step_size: float = DEFAULT_STEP_SIZE
    variant: str = "nlms"
    regularization: float = 1e-12
    input_bound: float = math.radians(2000.0)
    initial_weights: str = "average"
    on_nonfinite: str = "skip"

    def __post_init__(self) -> None:
        require_int("order", self.order, 1, 4096)
        require_choice("variant", self.variant, VARIANTS)
        require_nonnegative("regularization", self.regularization)
        require_positive("input_bound", self.input_bound)
        require_choice("initial_weights", self.initial_weights, INITIAL_WEIGHTS)
        check_on_nonfinite(self.on_nonfinite)
        require_range("step_size", self.step_size, 0.0, self.stable_step_limit, low_open=True)
        if self.step_size == self.stable_step_limit:
            raise SpecError(
                f"step_size = {self.step_size!r} is at the stability limit "
                f"{self.stable_step_limit!r} of {self.variant}; it must be below it"
            )

    @property
    def stable_step_limit(self) -> float:
        """The supremum of stable μ: 2 (NLMS) or 2/(K·input_bound²) (LMS)."""
        if self.variant == "nlms":
            return 2.0
        return 2.0 / (self.order * self.input_bound**2)


class PredictorState(NamedTuple):
    """:class:`ForwardLinearPredictor`'s live arrays (:mod:`gimbal_sim.filters.base`)."""

    skip: bool
    normalized: bool
    """NLMS (else LMS)."""
    constants: np.ndarray
    """(μ, ε, input bound (rad/s)); the bound applies to LMS only."""
    taps: np.ndarray
    """(B, 2, K) u = (y_{k−1}, …, y_{k−K}) per gimbal and axis (rad/s)."""
    weights: np.ndarray
    """(B, 2, K) w, tap 0 multiplying y_{k−1}."""
    started: np.ndarray
    """(B,) bool: the taps hold an accepted sample."""
    work: np.ndarray
    """(B, 2) the row's measured rates."""


@kernel(inline=True)
def predictor_measure(state, row, gyro, pairs):
    """The two axis rates into ``work[row]``; True when both are finite (and, for LMS,
    within the input bound)."""
    accepted = pass_through_measure(state, row, gyro, pairs)
    if not state.normalized:
        bound = state.constants[2]
        for axis in range(2):
            accepted &= abs(state.work[row, axis]) <= bound
    return accepted


@kernel(inline=True)
def predictor_step(state, row, gyro, pairs, estimate, rejected):
    """ŷ = wᵀu per axis, then the (N)LMS update and the tap shift (class docstring)."""
    accepted = predictor_measure(state, row, gyro, pairs)
    if not accepted and not state.skip:
        return NONFINITE_MEASUREMENT
    step_size, regularization = state.constants[0], state.constants[1]
    first = accepted and not state.started[row]
    if first:
        state.started[row] = True
    order = state.taps.shape[2]
    # no local names for the state's arrays: each would be reference-counted per row
    for axis in range(2):
        y = state.work[row, axis]
        if first:
            for k in range(order):
                state.taps[row, axis, k] = y
        prediction = 0.0
        for k in range(order):
            prediction += state.weights[row, axis, k] * state.taps[row, axis, k]
        estimate[row, axis] = prediction
        if accepted and not first:
            error = y - prediction
            if state.normalized:
                power = 0.0
                for k in range(order):
                    power += state.taps[row, axis, k] * state.taps[row, axis, k]
                error = error / (regularization + power)
            for k in range(order):
                state.weights[row, axis, k] += step_size * error * state.taps[row, axis, k]
            for k in range(order - 1, 0, -1):
                state.taps[row, axis, k] = state.taps[row, axis, k - 1]
            state.taps[row, axis, 0] = y
    rejected[row] = not accepted
    return OK


register_row_kernels(PredictorState, predictor_measure, predictor_step)


class ForwardLinearPredictor(FilterBase):
    """The paper's forward linear prediction (FLP) filter of each axis's gyro rate.

    An order-K transversal predictor estimates the rate sample y_k from the K
    before it, u_k = (y_{k−1}, …, y_{k−K}), and adapts its weights w by the
    prediction error (Widrow–Hoff LMS, or its normalized form):

    .. math::

        \\hat y_k = w_k^\\top u_k,\\qquad e_k = y_k - \\hat y_k,\\qquad
        w_{k+1} = w_k + \\mu\\,e_k\\,u_k \\;\\;\\text{(LMS)}\\quad\\text{or}\\quad
        w_{k+1} = w_k + \\frac{\\mu\\,e_k\\,u_k}{\\varepsilon + u_k^\\top u_k}
        \\;\\;\\text{(NLMS)}.

    The output ``Estimate.rate`` is the prediction ŷ_k: white noise is not
    predictable from the past, so the prediction keeps the signal and drops
    the noise (the adaptive line enhancer). It is made from samples up to
    k − 1 only, and it keeps the gyro drift (no drift estimate). Each batch
    element and axis has its own weights.

    Defaults: K = 64, μ = 0.002, NLMS, average initial weights, chosen by the
    study ``experiments/flp_study.py`` (the paper's values are lost). On the
    paper's simulation noise (white, variance 1 (°/s)², mean 0.5 °/s, 1 kHz)
    it scores each (K, μ) of a grid by the geometric mean of the error
    variance ratios (output − truth over raw noise) of three 60 s cases: at
    rest, a 2 °/s 1 Hz sine (the paper's two tests) and broadband random
    motion (2 °/s rms, 0–10 Hz), which penalizes the lag of long, slowly
    adapted predictors. The noise keeps falling with K up to the grid's 256,
    so K is capped at 64 by cost (0.4 µs per gimbal-tick at batch 256, within
    the stage's 0.5 µs budget; 0.9 µs at K = 128). At the defaults the ratios
    are 0.016 (rest; the paper's FLP 0.0119), 0.047 (sine; paper 0.093) and
    0.18 (random).

    The first accepted sample after a reset fills all K taps (no update); a
    rejected sample (non-finite, or beyond ``input_bound`` for LMS) neither
    enters the taps nor updates the weights, and the output is the prediction
    from the taps as they are.

    Row kernels ``predictor_measure(state, row, gyro, pairs) -> bool`` and
    ``predictor_step(state, row, gyro, pairs, estimate, rejected) -> status``
    on :class:`PredictorState` (:mod:`gimbal_sim.filters.base`).
    """

    def __init__(self, spec: ForwardLinearPredictorSpec | None = None) -> None:
        self.spec = spec or ForwardLinearPredictorSpec()
        super().__init__(self.spec.on_nonfinite)

    @property
    def weights(self) -> np.ndarray:
        """Current weights, (B, 2, K): [batch, axis, tap], tap 0 multiplying y_{k−1}."""
        return self._state.weights.copy()

    def _setup(self, batch, dt) -> None:
        spec = self.spec
        self._state = PredictorState(
            skip=spec.on_nonfinite == "skip",
            normalized=spec.variant == "nlms",
            constants=np.array([spec.step_size, spec.regularization, spec.input_bound]),
            taps=np.zeros((batch, 2, spec.order)),
            weights=np.zeros((batch, 2, spec.order)),
            started=np.zeros(batch, dtype=bool),
            work=np.zeros((batch, 2)),
        )

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._state.taps[rows] = 0.0
        self._state.weights[rows] = (
            1.0 / self.spec.order if self.spec.initial_weights == "average" else 0.0
        )
        self._state.started[rows] = False

    def kernel_state(self) -> PredictorState:
        return self._state
