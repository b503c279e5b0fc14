"""A noise stream: the sum of noise processes (:mod:`gimbal_sim.sensors.noise`) for rows
× channels signals, generated in whole blocks of :data:`~gimbal_sim.sensors.noise.BLOCK`
samples and taken a few at a time, in Python (:meth:`NoiseStream.take`) or by compiled
kernels (the stage-kernel contract of :mod:`gimbal_sim.kernels`) through
:meth:`NoiseStream.kernel_state`: :func:`noise_ready`, :func:`noise_value`,
:func:`noise_advance` take one row's next sample, each row at its own position.
Refilling stays in Python (:meth:`NoiseStream.ensure`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from gimbal_sim.kernels import kernel
from gimbal_sim.sensors.noise import BLOCK, row_generators


class NoiseState(NamedTuple):
    """The live arrays of a :class:`NoiseStream` that the kernels take samples from.

    Row r's samples not yet taken are ``buffer[r, position[r]:end[r]]``; a
    kernel takes one with :func:`noise_value` (per channel) and
    :func:`noise_advance`. A state of no rows (:data:`SILENT`) stands for a
    model without those noise terms: it gives no samples and needs none.
    """

    buffer: np.ndarray
    """(rows, capacity, channels) float: the samples generated."""
    position: np.ndarray
    """(rows,) intp: buffer index of each row's next sample."""
    end: np.ndarray
    """(rows,) intp: buffer index just past each row's last generated sample."""


SILENT = NoiseState(np.empty((0, 0, 0)), np.zeros(0, np.intp), np.zeros(0, np.intp))
"""The :class:`NoiseState` of no stream (a sensor model without those terms)."""


@kernel(counted=False)
def noise_silent(state: NoiseState) -> bool:
    """Whether ``state`` is :data:`SILENT` (a model without the stream)."""
    return state.end.size == 0


@kernel(counted=False)
def noise_ready(state: NoiseState, row: int) -> bool:
    """Whether ``row`` has a sample ready (always, for :data:`SILENT`)."""
    # an if, not ``or``: numba keeps reference counts across a short-circuit of array
    # reads, which would cost more than the rest of a sensor's tick
    if noise_silent(state):
        return True
    return state.position[row] < state.end[row]


@kernel(counted=False)
def noise_value(state: NoiseState, row: int, channel: int) -> float:
    """Channel ``channel`` of ``row``'s next sample (check :func:`noise_ready` first)."""
    return state.buffer[row, state.position[row], channel]


@kernel(counted=False)
def noise_advance(state: NoiseState, row: int) -> None:
    """Mark ``row``'s next sample taken (nothing for :data:`SILENT`)."""
    if not noise_silent(state):
        state.position[row] += 1


@kernel(counted=False)
def noise_short(position: np.ndarray, end: np.ndarray, n: int) -> bool:
    """Whether a row has fewer than ``n`` samples ready (a loop: no temporaries per tick)."""
    for row in range(position.size):
        if end[row] - position[row] < n:
            return True
    return False


class NoiseStream:
    """The sum of ``processes`` for ``rows`` × ``channels`` signals, taken a few samples at a time.

    Row r's process p draws from its own generator (:func:`row_generators`,
    seeded from ``rng`` here or from the generator given to
    :meth:`restart_rows`), so a row's samples do not depend on the other rows,
    on how the samples are taken (tick by tick or a record at once) nor on
    when the row was restarted: row k of rows restarted from g is, bit for bit,
    row k of a new stream of that many rows made from g.

    Each row is generated in whole blocks of :data:`BLOCK` samples from its
    (re)start on. A refill generates the next blocks of every row that would
    run short within a block, all in one vectorized call, so that rows at
    different points of their blocks (restarted at different ticks) still
    refill together, about once a block; generating a row's samples early
    changes none of them.

    Samples are taken in Python (:meth:`take`) or by compiled kernels through
    :meth:`kernel_state` (:func:`noise_value`, :func:`noise_advance`), each row
    at its own position. Refilling stays here: a kernel caller first calls
    :meth:`ensure` for the samples its ticks will take, so the samples are
    those a :meth:`take` would give.
    """

    def __init__(
        self, processes: Sequence, rows: int, channels: int, rng: np.random.Generator
    ) -> None:
        self.processes = list(processes)
        self.channels = channels
        self._rngs = row_generators(rng, rows, len(self.processes))
        self.states = [
            process.start(self._rngs[:, p], channels) for p, process in enumerate(self.processes)
        ]
        # row r's samples not yet taken are buffer[r, position[r]:end[r]]
        self._buffer = np.empty((rows, 0, channels))
        self._position = np.zeros(rows, dtype=np.intp)
        self._end = np.zeros(rows, dtype=np.intp)

    def kernel_state(self) -> NoiseState:
        """The live arrays the kernels take samples from (the stage-kernel contract of
        :mod:`gimbal_sim.kernels`); stale once :meth:`ensure` returns True."""
        return NoiseState(self._buffer, self._position, self._end)

    def ensure(self, n: int) -> bool:
        """Make every row's next ``n`` samples ready, generating blocks where they are short.

        Returns True when that replaced the buffer: a :meth:`kernel_state` taken
        before is then stale and must be taken again.
        """
        if not noise_short(self._position, self._end, n):
            return False
        buffer = self._buffer
        self._refill(n)
        return self._buffer is not buffer

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` samples, shape (rows, n, channels) (a view where every row is at
        the same position, as a stream only taken from here is: copy before keeping)."""
        self.ensure(n)
        start = self._position.min()
        if start == self._position.max():
            out = self._buffer[:, start : start + n]
        else:
            index = self._position[:, None, None] + np.arange(n)[:, None]
            out = np.take_along_axis(self._buffer, index, axis=1)
        self._position += n
        return out

    def restart_rows(self, rows: np.ndarray, rng: np.random.Generator) -> None:
        """Fresh generators (seeded from ``rng``) and processes for ``rows``.

        Their next sample is the first of their fresh streams; what was
        already drawn for them is dropped. The other rows are untouched.
        """
        fresh = row_generators(rng, rows.size, len(self.processes))
        self._rngs[rows] = fresh
        for p, (process, state) in enumerate(zip(self.processes, self.states, strict=True)):
            for key, value in process.start(fresh[:, p], self.channels).items():
                state[key][rows] = value
        self._end[rows] = self._position[rows]

    def _refill(self, n: int) -> None:
        """Generate each row's samples up to ``n`` past its position, and more.

        Every row whose samples end before h = position + n + BLOCK − 1 gets
        the blocks that take it to h or beyond, so rows end within about a
        block of each other after a refill and the next refill, a block later,
        takes them all again, however their blocks are shifted.
        """
        horizon = self._position + (n + BLOCK - 1)
        blocks = (np.maximum(horizon - self._end, 0) + BLOCK - 1) // BLOCK
        self._make_room(int(np.max(self._end + blocks * BLOCK)))
        for count in np.unique(blocks[blocks > 0]):
            group = np.flatnonzero(blocks == count)
            self._write(group, self._generate(group, int(count) * BLOCK))
        self._end += blocks * BLOCK

    def _write(self, group: np.ndarray, samples: np.ndarray) -> None:
        """Append ``samples`` (rows of ``group``) after each of those rows' samples."""
        ends = self._end[group]
        length = samples.shape[1]
        if np.all(ends == ends[0]):
            rows = slice(None) if group.size == self._end.size else group
            self._buffer[rows, ends[0] : ends[0] + length] = samples
        else:
            self._buffer[group[:, None], ends[:, None] + np.arange(length)] = samples

    def _make_room(self, extent: int) -> None:
        """Make buffer indices up to ``extent`` writable, moving the samples not yet taken."""
        capacity = self._buffer.shape[1]
        if extent <= capacity:
            return
        # everything from the earliest row's position on is kept (every row of a
        # stream stepped together is at that position)
        first = int(self._position.min())
        kept = int(self._end.max()) - first
        # a block of slack after the move, so that the samples kept (up to two
        # blocks a row) are moved about once a block, not at every refill
        length = extent - first + BLOCK
        if length > capacity:
            moved = np.empty((self._end.size, length, self.channels))
            moved[:, :kept] = self._buffer[:, first : first + kept]
            self._buffer = moved
        else:
            self._buffer[:, :kept] = self._buffer[:, first : first + kept]
        self._end -= first
        self._position -= first

    def _generate(self, group: np.ndarray, count: int) -> np.ndarray:
        """``count`` samples (a whole number of blocks) of the rows ``group``."""
        everyone = group.size == self._end.size
        shape = (group.size, count, self.channels)
        out = np.zeros(shape)
        for p, (process, state) in enumerate(zip(self.processes, self.states, strict=True)):
            if everyone:
                out += process.generate(state, shape, self._rngs[:, p])
                continue
            mine = {key: value[group] for key, value in state.items()}
            out += process.generate(mine, shape, self._rngs[group, p])
            for key, value in mine.items():
                state[key][group] = value
        return out
