"""How far a filter's output lags the true rate: cross-correlation lag and 63 % step time."""

from __future__ import annotations

import numpy as np


def correlation_lag(output: np.ndarray, truth: np.ndarray, dt: float, most: float) -> float:
    """Delay (s) of ``output`` behind ``truth`` that maximizes their cross-correlation.

    Both (B, T), means removed per gimbal; the correlation Σ_k y_{k+ℓ}·x_k is
    summed over the batch for lags 0 … ``most`` s and its peak refined by a
    parabola through the three samples around it (sub-sample resolution).
    """
    y = output - output.mean(axis=1, keepdims=True)
    x = truth - truth.mean(axis=1, keepdims=True)
    lags = np.arange(round(most / dt) + 1)
    n = x.shape[1]
    corr = np.array([np.sum(y[:, lag:] * x[:, : n - lag]) for lag in lags])
    k = int(np.argmax(corr))
    if 0 < k < lags.size - 1:
        a, b, c = corr[k - 1 : k + 2]
        k += 0.5 * (a - c) / (a - 2 * b + c)
    return float(k * dt)


def rise_to(step_response: np.ndarray, dt: float, fraction: float = 0.63) -> float:
    """Time (s) at which a normalized step response (T,) first reaches ``fraction``.

    Linear interpolation between the samples around the crossing; NaN if never.
    """
    above = np.flatnonzero(step_response >= fraction)
    if above.size == 0:
        return float("nan")
    k = int(above[0])
    if k == 0:
        return 0.0
    a, b = step_response[k - 1], step_response[k]
    return float((k - 1 + (fraction - a) / (b - a)) * dt)
