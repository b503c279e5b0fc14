"""The documented limits of a run: its length, its memory and the physical range of its motions.

Every bound a scenario, the command line or the Python API enforces before
work starts lives here, so that the error a user reads and the number in the
documentation are the same constant.

=========================  ===========================================================
limit                      why
=========================  ===========================================================
:data:`MAX_DURATION`       one hour of simulated time; longer studies run in pieces
:data:`MAX_RATE`           2000 °/s, the full-scale range class of MEMS gyros: a rate
                           command or a carrier rate beyond it is no gimbal test
:data:`MAX_ANGLE`          π rad: a carrier tilt amplitude beyond a half turn
:data:`MAX_DISPLACEMENT`   10 m of carrier translation amplitude
:data:`MAX_RATE_HZ`        100 kHz, the fastest physics or control rate accepted
:data:`MAX_RECORD_BYTES`   2 GiB, the most memory a run's record may take
:data:`MAX_BATCH`          100 000 gimbals side by side (each is its own MjData)
:data:`MAX_STEPS`          10⁹ steps of an episode or a timed block
:data:`MAX_SEED`           2⁶³ − 1: a gimbal's index is added to a seed within int64
:data:`MAX_POINTS`         100 000 points of one sweep
=========================  ===========================================================
"""

from __future__ import annotations

import math

from gimbal_sim.units import DEG
from gimbal_sim.validation import SpecError, require_batch

MAX_DURATION = 3600.0
"""Longest run (s)."""

MAX_RATE = 2000.0 * DEG
"""Largest commanded or carrier angular rate (rad/s): the ±2000 °/s gyro range class."""

MAX_ANGLE = math.pi
"""Largest carrier angle amplitude (rad)."""

MAX_DISPLACEMENT = 10.0
"""Largest carrier translation amplitude (m)."""

MAX_RATE_HZ = 100_000.0
"""Fastest physics or control rate (Hz)."""

AMPLITUDE_LIMITS = {
    "length": (MAX_DISPLACEMENT, "m"),
    "angle": (MAX_ANGLE, "rad"),
    "rate": (MAX_RATE, "rad/s"),
}
"""Largest amplitude of a profile component, per channel kind, with its unit."""

MAX_RECORD_BYTES = 2 * 2**30
"""Most memory (bytes) the record of one run may take."""

MAX_BATCH = 100_000
"""Most gimbals one run simulates side by side (each is its own MjData)."""

MAX_STEPS = 10**9
"""Most steps of an episode or a timed block: beyond it a count is a typo, not a study."""

MAX_SEED = 2**63 - 1
"""Largest seed: batches seed gimbal i with seed + i, which must stay within int64."""

MAX_POINTS = 100_000
"""Most points of one sweep (:func:`gimbal_sim.analysis.sweep.sweep_points`)."""

RECORD_BYTES_PER_TICK = 46 * 8 + 1
"""Bytes the loop records per gimbal and control tick: 46 floats (time 1, command,
torque command, motor torque, encoder, estimated rate, joint angle and line-of-sight
angles 2 each, true and measured rate 3 each, accelerometer pairs 4, payload rotation 9,
carrier position and velocity 6 each) and the filter's rejected flag, one byte (see
:class:`gimbal_sim.loop.Record`)."""


def run_ticks(
    duration: float,
    dt: float,
    batch: int,
    settle: float = 0.0,
    prefix: str = "",
    settle_key: str | None = None,
) -> int:
    """The control ticks of a run, refusing one too short to measure or too large to hold.

    Parameters
    ----------
    duration : float
        Length of the run (s).
    dt : float
        Control period (s).
    batch : int
        Gimbals simulated side by side.
    settle : float
        Time (s) the metrics leave out; at least two samples must follow it.
    prefix : str
        Put in front of the names in messages: ``"--"`` names the command-line flags.
    settle_key : str, optional
        The name of ``settle`` in messages (default ``prefix + "settle"``), e.g. one
        that says the user never gave it.

    Returns
    -------
    int
        ``round(duration / dt)``, the ticks :meth:`gimbal_sim.loop.ClosedLoop.run` records.

    Raises
    ------
    SpecError
        Naming the duration, batch and the bytes the record would need when it
        exceeds :data:`MAX_RECORD_BYTES`, or the duration when it gives fewer
        than one tick (two after ``settle``).
    """
    batch = require_batch(batch)
    ticks = round(duration / dt)
    if ticks < 1:
        raise SpecError(
            f"{prefix}duration = {duration!r} s is shorter than one control tick ({dt:g} s); "
            f"allowed: ≥ {dt:g} s"
        )
    # the record's time of tick k is at least k·dt: this many ticks lie at or after settle
    kept = ticks - math.ceil(settle / dt - 1e-9)
    if settle > 0 and kept < 2:
        key = settle_key or f"{prefix}settle"
        raise SpecError(
            f"{key} = {settle!r} s leaves {max(kept, 0)} sample(s) of a "
            f"{duration!r} s run ({ticks} ticks of {dt:g} s); at least 2 are required after it"
        )
    needed = ticks * batch * RECORD_BYTES_PER_TICK
    if needed > MAX_RECORD_BYTES:
        raise SpecError(
            f"{prefix}duration = {duration!r} s with {prefix}batch = {batch} records "
            f"{ticks} ticks of {batch} gimbal(s), {needed / 2**30:.3g} GiB; the limit is "
            f"{MAX_RECORD_BYTES / 2**30:g} GiB: shorten the run or the batch"
        )
    return ticks
