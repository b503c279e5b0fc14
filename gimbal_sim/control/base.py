"""What every shipped controller shares: the reset bookkeeping and the input checks.

A controller (see :class:`gimbal_sim.stages.Controller`) is reset for a batch
of B gimbals at a control period T, or restarted for some of them only; its
inputs are checked every step. :class:`ControllerBase` does both once, so that
each controller writes only its own state: ``_start(batch, dt)`` (a full
reset) and ``_restart(rows)`` (a partial one).
"""

from __future__ import annotations

import numpy as np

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
    """``value`` as a float array of ``shape``; refuses a wrong shape and non-finite entries.

    Raises :class:`~gimbal_sim.validation.SpecError` for the shape and
    :class:`NonFiniteInputError` naming the batch elements for NaN or ±inf.
    """
    arr = np.asarray(value, dtype=float)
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
