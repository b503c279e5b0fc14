"""A Butterworth low-pass filter of the gyro rate, applied one tick at a time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import signal

from gimbal_sim.filters.base import FilterBase, check_on_nonfinite, register_row_kernels
from gimbal_sim.filters.passthrough import pass_through_measure
from gimbal_sim.kernels import NONFINITE_MEASUREMENT, OK, kernel
from gimbal_sim.limits import MAX_RATE_HZ
from gimbal_sim.validation import SpecError, as_float, require_choice, require_int, require_range

INITIAL_STATES = ("zero", "first_sample")

MIN_CUTOFF_HZ = 0.01
"""Lowest cutoff (Hz) the design accepts."""


@dataclass(frozen=True)
class LowPassSpec:
    """Configuration of :class:`LowPassFilter`.

    The defaults are the paper's comparison filter: 2nd order, 20 Hz.

    Attributes
    ----------
    order : int
        Butterworth order, 1 … 10.
    cutoff_hz : float
        −3 dB frequency (Hz), ≥ :data:`MIN_CUTOFF_HZ`; below the Nyquist frequency 1/(2·dt).
    initial_state : {"zero", "first_sample"}
        The filter state at reset: zero (as ``scipy.signal.sosfilt`` without
        ``zi``), or the steady state of a constant input equal to the first
        accepted sample (``sosfilt_zi`` scaled by it), which avoids the start-up
        transient of a gyro offset.
    on_nonfinite : {"skip", "raise"}
        See :mod:`gimbal_sim.filters.base`.
    """

    order: int = 2
    cutoff_hz: float = 20.0
    initial_state: str = "zero"
    on_nonfinite: str = "skip"

    def __post_init__(self) -> None:
        require_int("order", self.order, 1, 10)
        # below 0.01 Hz the design is numerically singular at the fastest sample rates
        cutoff = as_float("cutoff_hz", self.cutoff_hz)
        require_range("cutoff_hz", cutoff, MIN_CUTOFF_HZ, MAX_RATE_HZ / 2)
        object.__setattr__(self, "cutoff_hz", cutoff)
        require_choice("initial_state", self.initial_state, INITIAL_STATES)
        check_on_nonfinite(self.on_nonfinite)


class LowPassState(NamedTuple):
    """:class:`LowPassFilter`'s live arrays (:mod:`gimbal_sim.filters.base`)."""

    skip: bool
    first_sample: bool
    """Start each gimbal at the steady state of its first accepted sample."""
    sos: np.ndarray
    """(S, 6) second-order sections (b₀, b₁, b₂, 1, a₁, a₂)."""
    unit_state: np.ndarray
    """(S, 2) the sections' steady state for a constant input 1 (``sosfilt_zi``)."""
    sections: np.ndarray
    """(B, 2, S, 2) each gimbal's, axis's and section's (z₀, z₁)."""
    last: np.ndarray
    """(B, 2) the last output (rad/s)."""
    started: np.ndarray
    """(B,) bool: an accepted sample since the reset."""
    work: np.ndarray
    """(B, 2) the row's measured rates."""


@kernel(inline=True)
def lowpass_step(state, row, gyro, pairs, estimate, rejected):
    """The cascade of sections (class docstring) on each axis's rate; a rejected
    measurement keeps the state and outputs the last output."""
    accepted = pass_through_measure(state, row, gyro, pairs)
    if not accepted and not state.skip:
        return NONFINITE_MEASUREMENT
    rejected[row] = not accepted
    if accepted:
        # no local names for the state's arrays: each would be reference-counted per row
        fresh = state.first_sample and not state.started[row]
        state.started[row] = True
        for axis in range(2):
            y = state.work[row, axis]
            for s in range(state.sos.shape[0]):
                if fresh:
                    state.sections[row, axis, s, 0] = state.unit_state[s, 0] * y
                    state.sections[row, axis, s, 1] = state.unit_state[s, 1] * y
            for s in range(state.sos.shape[0]):
                b0, b1, b2 = state.sos[s, 0], state.sos[s, 1], state.sos[s, 2]
                a1, a2 = state.sos[s, 4], state.sos[s, 5]
                out = b0 * y + state.sections[row, axis, s, 0]
                state.sections[row, axis, s, 0] = (
                    b1 * y - a1 * out + state.sections[row, axis, s, 1]
                )
                state.sections[row, axis, s, 1] = b2 * y - a2 * out
                y = out
            state.last[row, axis] = y
    for axis in range(2):
        estimate[row, axis] = state.last[row, axis]
    return OK


register_row_kernels(LowPassState, pass_through_measure, lowpass_step)


class LowPassFilter(FilterBase):
    """Butterworth low-pass of each axis's gyro rate, state carried between ticks.

    Designed with ``scipy.signal.butter(order, cutoff_hz, fs=1/dt,
    output="sos")`` and run as a cascade of second-order sections in
    transposed direct form II, the recursion of ``scipy.signal.sosfilt``:
    for each section with coefficients (b₀, b₁, b₂, 1, a₁, a₂) and state
    (z₀, z₁),

    .. math::

        y = b_0 x + z_0,\\quad z_0 \\leftarrow b_1 x - a_1 y + z_1,\\quad
        z_1 \\leftarrow b_2 x - a_2 y,

    the output y of one section being the input x of the next. Only
    ``Estimate.rate`` is given. A rejected batch element keeps its state and
    outputs its last output. Row kernels: the pass-through's
    ``pass_through_measure`` and ``lowpass_step(state, row, gyro, pairs,
    estimate, rejected) -> status`` on :class:`LowPassState`
    (:mod:`gimbal_sim.filters.base`).
    """

    def __init__(self, spec: LowPassSpec | None = None) -> None:
        self.spec = spec or LowPassSpec()
        super().__init__(self.spec.on_nonfinite)

    @property
    def sos(self) -> np.ndarray:
        """The second-order sections (S, 6) of the design of the last full reset."""
        return self._state.sos.copy()

    def _setup(self, batch, dt) -> None:
        nyquist = 0.5 / dt
        if self.spec.cutoff_hz >= nyquist:
            raise SpecError(
                f"cutoff_hz = {self.spec.cutoff_hz!r} is not below the Nyquist frequency "
                f"{nyquist:g} Hz of dt = {dt:g} s"
            )
        sos = signal.butter(self.spec.order, self.spec.cutoff_hz, fs=1.0 / dt, output="sos")
        self._state = LowPassState(
            skip=self.spec.on_nonfinite == "skip",
            first_sample=self.spec.initial_state == "first_sample",
            sos=np.ascontiguousarray(sos),
            unit_state=np.ascontiguousarray(signal.sosfilt_zi(sos)),
            sections=np.zeros((batch, 2, len(sos), 2)),
            last=np.zeros((batch, 2)),
            started=np.zeros(batch, dtype=bool),
            work=np.zeros((batch, 2)),
        )

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._state.sections[rows] = 0.0
        self._state.last[rows] = 0.0
        self._state.started[rows] = False

    def kernel_state(self) -> LowPassState:
        return self._state
