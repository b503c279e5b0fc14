"""How a row is timed, and the entry each filter or stage row becomes."""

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


def warm_timed(run: Callable[[int], None], ticks: int, repeat: int) -> float:
    """:func:`timed` after a warm-up of a tenth of a block (at least one tick)."""
    return timed(run, ticks, repeat, warm_up=max(1, ticks // 10))


def repeated(call: Callable[..., object], *args: object) -> Callable[[int], None]:
    """``run(n)``: ``call(*args)`` n times, each result dropped as the next comes (kept, a
    block's arrays would time the allocator). The arguments are passed, not closed over in
    a lambda: a row of a fraction of a µs (Gymnasium's wrappers) would time the extra call."""

    def run(n: int) -> None:
        for _ in range(n):
            call(*args)

    return run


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


def text_table(columns: list[tuple[str, str, str]], rows: list[dict], ratios: dict) -> list[str]:
    """Rows as fixed-width text lines, then one line per ratio.

    ``columns`` holds (key, header, format spec) per column, e.g. ``("batch", "batch",
    "5d")``; a header is padded to the spec's width, on the right of a number column.
    Ratios that are None are left out.
    """

    def head(header: str, spec: str) -> str:
        width = int("".join(c for c in spec.split(".")[0] if c.isdigit()) or 0)
        return f"{header:{'>' if spec[-1] in 'df' else '<'}{width}s}"

    lines = [" ".join(head(header, spec) for _, header, spec in columns).rstrip()]
    lines += [" ".join(f"{r[key]:{spec}}" for key, _, spec in columns) for r in rows]
    lines.append("")
    lines += [f"{key:45s} {value:.2f}" for key, value in ratios.items() if value is not None]
    return lines
