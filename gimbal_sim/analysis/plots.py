"""Figures of a closed-loop run (matplotlib).

The module leaves matplotlib's backend alone (a notebook keeps its own); the
command line picks a headless one when there is no display.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from gimbal_sim.analysis.metrics import axis_signals
from gimbal_sim.loop import Record
from gimbal_sim.signals import AXES, GYRO_COMPONENT

CAPTION_WIDTH = 170
"""Characters per line of a time plot's caption (the figure is 12 in wide at 7 pt)."""

CAPTION_LINE = 0.14
"""Inches of figure height per caption line (7 pt type)."""


def plot_run(
    record: Record,
    path: str | Path,
    title: str = "",
    notes: Sequence[str] = (),
    gimbal: int = 0,
) -> None:
    """Time plot of one gimbal of a run: disturbance and line-of-sight rate,
    sensed and estimated rate, pointing error, and motor torque, per axis.

    ``notes`` (sentences, e.g. why a metric is undefined or what makes the
    pointing error drift; see :func:`gimbal_sim.analysis.metrics.loop_metrics`) are
    printed as a caption under the panels.
    """
    a = record.arrays
    s = axis_signals(record, settle=0.0)
    t = a["time"][gimbal]
    deg = np.rad2deg(1.0)
    caption = "\n".join(
        textwrap.fill(note, CAPTION_WIDTH, subsequent_indent="    ") for note in notes
    )
    lines = caption.count("\n") + 1 if caption else 0
    fig = plt.figure(figsize=(12, 10 + CAPTION_LINE * lines), layout="constrained")
    panels, below = fig.subfigures(2, 1, height_ratios=(10, max(CAPTION_LINE * lines, 1e-3)))
    rows = panels.subplots(4, 2, sharex=True)
    for i, axis in enumerate(AXES):
        top, mid, err, low = rows[:, i]
        top.plot(t, deg * s["carrier_rate"][gimbal, :, i], color="0.6", lw=1, label="carrier")
        top.plot(t, deg * s["rate_error"][gimbal, :, i], color="C3", lw=1, label="line of sight")
        top.set_ylabel("inertial rate (deg/s)")
        top.set_title(f"{axis}")
        top.legend(loc="upper right", fontsize=8)
        gyro = GYRO_COMPONENT[i]
        mid.plot(t, deg * a["measured_rate"][gimbal, :, gyro], color="0.7", lw=0.6, label="gyro")
        mid.plot(t, deg * a["estimated_rate"][gimbal, :, i], color="C0", lw=1, label="estimate")
        mid.plot(t, deg * a["true_rate"][gimbal, :, gyro], color="k", lw=0.8, label="true")
        mid.plot(t, deg * a["command"][gimbal, :, i], color="C2", lw=0.8, ls="--", label="command")
        mid.set_ylabel("rate (deg/s)")
        mid.legend(loc="upper right", fontsize=8, ncol=2)
        err.plot(t, 3600 * deg * s["angle_error"][gimbal, :, i], color="C4", lw=1)
        err.set_ylabel("pointing error (arcsec)")
        low.plot(t, a["motor_torque"][gimbal, :, i], color="C1", lw=1)
        low.set_ylabel("motor torque (N·m)")
        low.set_xlabel("time (s)")
    if title:
        panels.suptitle(title)
    if caption:
        below.text(0.01, 0.5, caption, fontsize=7, ha="left", va="center")
    fig.savefig(path, dpi=110)
    plt.close(fig)
