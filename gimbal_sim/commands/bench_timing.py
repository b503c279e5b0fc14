"""How ``gimbal-sim bench`` times a row, and the entry each filter or stage row becomes."""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable


def timed(run: Callable[[int], None], ticks: int, repeat: int, warm_up: int = 0) -> float:
    """Median seconds per tick of ``run(ticks)`` over ``repeat`` blocks, after ``run(warm_up)``.

    The median of blocks, not their mean: on a shared machine one block
    slowed by another process does not move it.
    """
    if warm_up:
        run(warm_up)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run(ticks)
        times.append((time.perf_counter() - start) / ticks)
    return statistics.median(times)


def entry(name: str, batch: int, regime: str, seconds: float, ticks: int) -> dict:
    """The JSON row of a filter or stage (printed to stderr as it is measured)."""
    print(
        f"  {name:16s} batch {batch:4d} {regime:15s} {seconds * 1e6:10.2f} µs/tick",
        file=sys.stderr,
    )
    return {
        "filter": name,
        "batch": batch,
        "regime": regime,
        "ticks": ticks,
        "us_per_tick": seconds * 1e6,
        "us_per_gimbal_tick": seconds * 1e6 / batch,
    }
