"""Analysis of runs and loops: metrics, the linear model, frequency responses, sweeps, figures.

=====================  ==========================================================
module                 holds
=====================  ==========================================================
:mod:`.metrics`        a run's metrics (LOS rate, jitter, estimation error)
:mod:`.linear`         the linear single-axis model: plant, open loop, isolation
:mod:`.frf`            measured frequency responses and stability margins
:mod:`.sweep`          parameter sweeps over scenarios, their tables and figures
:mod:`.plots`          the figures of a run
:mod:`.video`          an episode as MP4 or GIF (extra ``video``)
=====================  ==========================================================

Each is imported on its own (``from gimbal_sim.analysis import linear``):
they pull in matplotlib, python-control or imageio only where used.
"""
