"""The physics steps of a batch of gimbals on several threads.

MuJoCo's ``mj_step`` releases the GIL while it steps, and each gimbal has a
``MjData`` of its own (the models are only read), so the B steps of a tick
can run side by side. :func:`step_batch` splits the batch into one
contiguous part per thread, steps the last part on the calling thread and
the others on a pool kept for the process, and returns when every part is
done. Each data is stepped by one thread with the same operations as on one,
so the result is the same bit for bit whatever the thread count; only the
time differs. Measured on the shipped model at 256 gimbals (2 vCPU): 3.7 µs
a gimbal-step one after another, 2.3 µs on two threads, 3.0 µs for
``mujoco.rollout`` on two (which also sets and copies out each state).

Each thread takes at least :data:`PARALLEL_BATCH` gimbals: on fewer the pool's
hand-over would cost more than it saves, and a small batch steps on the calling
thread.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import mujoco

from gimbal_sim.validation import SpecError

PARALLEL_BATCH = 32
"""The fewest gimbals a thread's part of the batch holds."""

_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def default_threads() -> int:
    """``$GIMBAL_SIM_PHYSICS_THREADS`` if set (a whole number ≥ 1), else the CPUs this
    process may run on, at most 2 (the measured gain flattens there on small models)."""
    value = os.environ.get("GIMBAL_SIM_PHYSICS_THREADS")
    if value is None:
        return min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    return require_threads("GIMBAL_SIM_PHYSICS_THREADS", value)


def require_threads(key: str, value: object) -> int:
    """``value`` as a thread count, or a :class:`SpecError` naming ``key``."""
    try:
        threads = int(value) if not isinstance(value, bool) else None
    except (TypeError, ValueError):
        threads = None
    if threads is None or threads < 1 or str(value).strip() != str(threads):
        raise SpecError(f"{key} = {value!r}; a whole number of threads ≥ 1 is required")
    return threads


def _step_part(pairs: Sequence[tuple]) -> None:
    step = mujoco.mj_step
    for model, data in pairs:
        step(model, data)


def step_batch(pairs: Sequence[tuple], threads: int) -> None:
    """``mj_step`` of every (model, data) of ``pairs``, on up to ``threads`` threads."""
    global _pool, _pool_size
    if len(pairs) < 2 * PARALLEL_BATCH or threads == 1:
        _step_part(pairs)
        return
    parts = min(threads, len(pairs) // PARALLEL_BATCH)
    if _pool_size < parts - 1:
        _pool = ThreadPoolExecutor(max_workers=parts - 1, thread_name_prefix="gimbal_sim-physics")
        _pool_size = parts - 1
    size = -(-len(pairs) // parts)
    chunks = [pairs[k * size : (k + 1) * size] for k in range(parts)]
    futures = [_pool.submit(_step_part, chunk) for chunk in chunks[:-1]]
    _step_part(chunks[-1])
    for future in futures:
        future.result()
