"""Sums of sinusoids with analytic derivatives, as the weights of one matrix product.

The fixed (multi-)sines of :mod:`~gimbal_sim.profiles.periodic` and the
random vibration of :mod:`~gimbal_sim.profiles.random_vibration` are both
p = Σₖ cₖ sin(ωₖ t + φₖ) per channel; they share these weights, which
:func:`gimbal_sim.profiles.kernels.sine_sum_add` evaluates.
"""

from __future__ import annotations

import numpy as np


def sine_weights(amplitude: np.ndarray, omega: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Weights W with [sin ωₖt, cos ωₖt]ₖ · W = (p, v, a) for p = Σₖ cₖ sin(ωₖ t + φₖ).

    From sin(ωt + φ) = sin ωt cos φ + cos ωt sin φ, with α = c cos φ and
    β = c sin φ:

    ======  ==========  =========
    row     sin ωt      cos ωt
    ======  ==========  =========
    p       α           β
    v       −ω β        ω α
    a       −ω² α       −ω² β
    ======  ==========  =========

    Parameters
    ----------
    amplitude, phase : ndarray, shape (B, n, K)
        cₖ (in the channel's SI unit) and φₖ (rad) per batch element, channel and tone.
    omega : ndarray, shape (K,)
        ωₖ (rad/s).

    Returns
    -------
    ndarray, shape (B, 2K, 3n)
        W, columns ordered (p, v, a) × channel.
    """
    alpha, beta = amplitude * np.cos(phase), amplitude * np.sin(phase)
    sin_rows = np.stack([alpha, -omega * beta, -(omega**2) * alpha], axis=1)
    cos_rows = np.stack([beta, omega * alpha, -(omega**2) * beta], axis=1)
    weights = np.concatenate([sin_rows, cos_rows], axis=-1)  # (B, 3, n, 2K)
    return weights.transpose(0, 3, 1, 2).reshape(amplitude.shape[0], 2 * omega.size, -1)
