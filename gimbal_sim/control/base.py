"""What every shipped controller shares: the reset bookkeeping, the input checks, the kernels.

A controller (see :class:`gimbal_sim.stages.Controller`) is reset for a batch
of B gimbals at a control period T, or restarted for some of them only; its
inputs are checked every step. :class:`ControllerBase` does both once, so that
each controller writes only its own state: ``_start(batch, dt)`` (a full
reset) and ``_restart(rows)`` (a partial one).

The controller kernels (the stage-kernel contract of :mod:`gimbal_sim.kernels`)
---------------------------------------------------------------------------------
Every shipped controller's ``kernel_state()`` returns a NamedTuple of its live
arrays (valid until its next full reset), or None where it cannot be
compiled (a wrapper around a user's controller). Three functions of one row
(one gimbal) reach any of them, whatever the composition:

- ``controller_row(state, row, command, rate, gyro, encoder, torque) -> status``:
  one tick of the controller for gimbal ``row``: ``command`` (2,) the rate
  command (rad/s), ``rate`` (2,) the filter's rate estimate (rad/s), ``gyro``
  (3,) the IMU gyro (rad/s), ``encoder`` (2,) the encoders (rad); writes
  ``torque`` (2,) in N·m. Returns :data:`~gimbal_sim.kernels.OK`, or
  :data:`~gimbal_sim.kernels.NONFINITE_CONTROLLER_INPUT` before changing any
  state where an input the controller reads is not finite.
- ``controller_restart_row(state, row)``: restart gimbal ``row`` from rest (a
  partial reset of that row).
- ``controller_reads_finite(state, command, rate, gyro, encoder) -> bool``:
  whether every input the controller (and all it wraps) reads is finite.

Each is dispatched at compile time on the NamedTuple's class to the kernels
the controller's module registered with :func:`register_kernels`. That is how
a wrapper (pointing loop, calibration, torque shaping) composes with what it
wraps: its state holds the inner controller's state, and its row kernel calls
``controller_row(state.inner, ...)``, which numba resolves to the inner
module's kernel when it compiles the wrapper for that composition. (A kernel
calling itself through the dispatch, e.g. a shaping around a shaping, is
refused by numba; no shipped composition nests a wrapper in its own kind.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numba.extending import overload

from gimbal_sim.kernels import OK, kernel
from gimbal_sim.validation import (
    SpecError,
    as_float,
    require_batch,
    require_positive,
    require_reset_indices,
)


class NonFiniteInputError(ValueError):
    """A controller input (command, estimate or encoder) holds NaN or ±inf."""


def checked_input(key: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a C-contiguous float array of ``shape`` (the one layout the kernels are
    compiled for: a strided slice would compile each of them a second time); refuses a
    wrong shape and non-finite entries.

    Raises :class:`~gimbal_sim.validation.SpecError` for the shape and
    :class:`NonFiniteInputError` naming the batch elements for NaN or ±inf.
    """
    arr = np.ascontiguousarray(value, dtype=float)
    if arr.shape != shape:
        raise SpecError(f"{key} has shape {arr.shape}; expected {shape}")
    if not np.isfinite(arr).all():
        bad = ~np.isfinite(arr)
        rows = np.flatnonzero(bad.reshape(shape[0], -1).any(axis=1))
        raise NonFiniteInputError(
            f"{key} holds non-finite values at batch element(s) {rows[:10].tolist()} "
            f"(first: {float(arr[bad][0])!r}); the controller refuses to propagate them"
        )
    return arr


@kernel
def all_finite(values: np.ndarray) -> bool:
    """Whether every entry of the 1-D ``values`` is finite."""
    # one return and no branch per entry: compact code where it is inlined
    finite = True
    for i in range(values.shape[0]):
        finite &= math.isfinite(values[i])
    return finite


class ControllerKernels(NamedTuple):
    """The row kernels of one controller state class (module docstring)."""

    step: Callable[..., int]
    restart: Callable[..., None]
    reads_finite: Callable[..., bool]


_KERNELS: dict[type, ControllerKernels] = {}


def register_kernels(
    state_class: type,
    step: Callable[..., int],
    restart: Callable[..., None],
    reads_finite: Callable[..., bool],
) -> None:
    """Make :func:`controller_row` and its siblings reach ``state_class``'s kernels."""
    _KERNELS[state_class] = ControllerKernels(step, restart, reads_finite)


def _target(state: Any, kind: str) -> Callable[..., Any] | None:
    """Field ``kind`` of the kernels registered for the numba type ``state``, or None."""
    kernels = _KERNELS.get(getattr(state, "instance_class", None))
    return None if kernels is None else getattr(kernels, kind)


def controller_row(
    state: Any,
    row: int,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """One tick of gimbal ``row`` of any shipped controller's state (module docstring)."""
    return _KERNELS[type(state)].step(state, row, command, rate, gyro, encoder, torque)


@overload(controller_row)
def _controller_row(state, row, command, rate, gyro, encoder, torque):
    step = _target(state, "step")
    if step is None:
        return None

    def implementation(state, row, command, rate, gyro, encoder, torque):
        return step(state, row, command, rate, gyro, encoder, torque)

    return implementation


def controller_restart_row(state: Any, row: int) -> None:
    """Gimbal ``row`` of any shipped controller's state from rest (module docstring)."""
    _KERNELS[type(state)].restart(state, row)


@overload(controller_restart_row)
def _controller_restart_row(state, row):
    restart = _target(state, "restart")
    if restart is None:
        return None

    def implementation(state, row):
        restart(state, row)

    return implementation


def controller_reads_finite(
    state: Any, command: np.ndarray, rate: np.ndarray, gyro: np.ndarray, encoder: np.ndarray
) -> bool:
    """Whether every input any shipped controller's state reads is finite (module docstring)."""
    return _KERNELS[type(state)].reads_finite(state, command, rate, gyro, encoder)


@overload(controller_reads_finite)
def _controller_reads_finite(state, command, rate, gyro, encoder):
    reads_finite = _target(state, "reads_finite")
    if reads_finite is None:
        return None

    def implementation(state, command, rate, gyro, encoder):
        return reads_finite(state, command, rate, gyro, encoder)

    return implementation


@kernel(allocates=False)
def controller_rows(
    state: Any,
    command: np.ndarray,
    rate: np.ndarray,
    gyro: np.ndarray,
    encoder: np.ndarray,
    torque: np.ndarray,
) -> int:
    """:func:`controller_row` of every row of the (B, ...) arrays; the first status that is
    not OK (its row and those after it untouched), else OK."""
    for row in range(command.shape[0]):
        status = controller_row(
            state, row, command[row], rate[row], gyro[row], encoder[row], torque[row]
        )
        if status != OK:
            return status
    return OK


@kernel(allocates=False)
def restart_rows(state: Any, rows: np.ndarray) -> None:
    """:func:`controller_restart_row` of every row in ``rows`` (a controller's ``_restart``)."""
    for row in rows:
        controller_restart_row(state, row)


class ControllerBase:
    """Reset bookkeeping of a batch-first controller.

    :meth:`reset` checks its arguments, then calls ``_start(batch, dt)`` for a
    full reset (which may refuse the period, before anything changes) or
    ``_restart(rows)`` for a partial one, which keeps the batch and period of
    the last full reset.
    """

    _batch: int | None = None
    _dt: float | None = None

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None:
        """Start ``batch`` controllers at period ``dt`` (s), or restart only ``indices``."""
        batch = require_batch(batch)
        dt = as_float("dt", dt)
        require_positive("dt", dt)
        selection = require_reset_indices(indices, batch)
        if selection is not None:
            if (self._batch, self._dt) != (batch, dt):
                raise SpecError(
                    f"partial reset with batch = {batch}, dt = {dt} of a controller running "
                    f"with batch = {self._batch}, dt = {self._dt}; "
                    "reset all elements first"
                )
            self._restart(selection)
            return
        self._start(batch, dt)
        self._batch, self._dt = batch, dt

    def _start(self, batch: int, dt: float) -> None:
        raise NotImplementedError

    def _restart(self, rows: np.ndarray) -> None:
        raise NotImplementedError

    def _require_started(self) -> tuple[int, float]:
        if self._batch is None or self._dt is None:
            raise RuntimeError(f"{type(self).__name__}.step called before reset")
        return self._batch, self._dt
