"""The shipped stages' arrays and constants as the kernels take them (:mod:`gimbal_sim.fused`)."""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter_zi

from gimbal_sim.profiles.base import Profile
from gimbal_sim.profiles.periodic import _FixedSines
from gimbal_sim.profiles.random_vibration import _RandomVibration
from gimbal_sim.sensors.models import _InertialSensorModel
from gimbal_sim.sensors.noise import NoiseStream

SINE_COMPONENTS = (_FixedSines, _RandomVibration)
"""Profile components that are sums of sines (``sine_sum``): the ones the kernels evaluate."""

ProfileArrays = tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
"""A profile as the kernels take it: per component, its sine weights, ωₖ (rad/s) and
profile channel indices."""


def sine_profile_arrays(profile: Profile) -> ProfileArrays:
    """Each component's sine weights, ωₖ (rad/s) and profile channel indices.

    The weights are the components' own arrays (a partial reset writes into
    them in place); a full reset of a random vibration replaces them, which
    :class:`LiveProfileArrays` watches for.
    """
    if not profile._components:
        return zero_profile_arrays(len(profile.channels))
    return tuple(
        (
            component._weights,
            component._omega if isinstance(component, _FixedSines) else component.omega,
            np.arange(len(profile.channels))[index],
        )
        for component, index in profile._components
    )


class LiveProfileArrays:
    """:func:`sine_profile_arrays` of a profile, rebuilt only when a component's weights
    were replaced (fixed sines never replace theirs, so a Sway tick checks nothing)."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self._random = [c for c, _ in profile._components if isinstance(c, _RandomVibration)]
        self._seen: list[np.ndarray] = []
        self.arrays: tuple | None = None

    def _refresh(self) -> None:
        self.arrays = sine_profile_arrays(self.profile)
        self._seen = [c._weights for c in self._random]

    def get(self) -> ProfileArrays:
        if self.arrays is None or (
            self._random
            and any(c._weights is not w for c, w in zip(self._random, self._seen, strict=True))
        ):
            self._refresh()
        return self.arrays


def zero_profile_arrays(width: int) -> ProfileArrays:
    """A one-tone sine sum with zero weights on ``width`` channels: exactly 0.0 everywhere,
    what the loop commands without a command profile, and what a profile without
    components gives (numba cannot iterate over an empty tuple)."""
    return ((np.zeros((1, 2, 3 * width)), np.zeros(1), np.arange(width)),)


def sensor_constants(model: _InertialSensorModel) -> dict[str, np.ndarray | float]:
    """The kernel's view of a sensor model's configuration (fixed between full resets)."""
    spec = model.spec
    full_scale, lsb = spec.range, spec.lsb
    code = math.floor(full_scale / lsb) if 0 < full_scale < math.inf and lsb > 0 else math.inf
    b, a = model._filter if model._filter is not None else (np.empty(0), np.empty(0))
    return {
        "matrix": np.empty((0, 0)) if model._matrix is None else model._matrix,
        "ramp": model._ramp / model.fs if model._ramp > 0 else 0.0,
        "b": b,
        "a": a,
        "zi_unit": lfilter_zi(b, a) if b.size else np.empty(0),
        "limits": np.array([full_scale, lsb, code], dtype=float),
        # the noise of a model without noise terms (it has no stream)
        "silent": np.zeros((len(model.tick), 1, 3)),
    }


def noise_buffer(stream: NoiseStream | None, silent: np.ndarray) -> tuple[np.ndarray, int]:
    """A stream's buffer and the index of this tick's sample (``silent``, zeros, when the
    model has no noise terms)."""
    if stream is None:
        return silent, 0
    return stream._buffer, stream._position
