"""A Butterworth low-pass filter of the gyro rate, applied one tick at a time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from gimbal_sim.filters.base import FilterBase, check_on_nonfinite
from gimbal_sim.limits import MAX_RATE_HZ
from gimbal_sim.signals import Estimate, Measurement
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
    outputs its last output.
    """

    def __init__(self, spec: LowPassSpec | None = None) -> None:
        self.spec = spec or LowPassSpec()
        super().__init__(self.spec.on_nonfinite)

    def _setup(self, batch, dt) -> None:
        nyquist = 0.5 / dt
        if self.spec.cutoff_hz >= nyquist:
            raise SpecError(
                f"cutoff_hz = {self.spec.cutoff_hz!r} is not below the Nyquist frequency "
                f"{nyquist:g} Hz of dt = {dt:g} s"
            )
        self.sos = signal.butter(self.spec.order, self.spec.cutoff_hz, fs=1.0 / dt, output="sos")
        self._unit_state = signal.sosfilt_zi(self.sos)  # (sections, 2), steady state for input 1
        self._state = np.zeros((batch, 2, len(self.sos), 2))
        self._last = np.zeros((batch, 2))
        self._started = np.zeros(batch, dtype=bool)

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = slice(None) if indices is None else indices
        self._state[rows] = 0.0
        self._last[rows] = 0.0
        self._started[rows] = False

    def step(self, measurement: Measurement) -> Estimate:
        self._check(measurement)
        x = measurement.axis_rates()
        rejected = self._screen(x)
        if rejected.any():
            x = np.where(rejected[:, None], 0.0, x)
        if self.spec.initial_state == "first_sample" and not self._started.all():
            first = ~self._started & ~rejected
            self._state[first] = self._unit_state * x[first][:, :, None, None]
        self._started |= ~rejected
        old = self._state
        state = old.copy()
        y = x
        for s, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            z0, z1 = state[:, :, s, 0], state[:, :, s, 1]
            out = b0 * y + z0
            state[:, :, s, 0] = b1 * y - a1 * out + z1
            state[:, :, s, 1] = b2 * y - a2 * out
            y = out
        if rejected.any():
            y = np.where(rejected[:, None], self._last, y)
            state[rejected] = old[rejected]
        self._state = state
        self._last = y
        return Estimate(rate=y.copy(), rejected=rejected)
