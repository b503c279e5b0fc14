"""Controller tuning through the gym interface.

==========================================  =============================================
:func:`tune`, :func:`resume`                a tuning run, and its continuation from a journal
:func:`evaluate`                            costs (C, S) of candidates on seeds, in one run
:mod:`~gimbal_sim.tuning.space`             which parameters, within which bounds
:mod:`~gimbal_sim.tuning.methods`           CMA-ES, differential evolution + Nelder–Mead, Optuna
:mod:`~gimbal_sim.tuning.journal`           ``history.jsonl``, appended as batches complete
:mod:`~gimbal_sim.tuning.results`           ``best.json``, ``tuned.toml``, ``convergence.png``
==========================================  =============================================

A controller takes part through the contract of :mod:`gimbal_sim.tunable`;
nothing here knows any particular controller.
"""

from gimbal_sim.tuning.evaluate import Evaluator, evaluate
from gimbal_sim.tuning.tune import TuneResult, resume, tune

__all__ = ["Evaluator", "TuneResult", "evaluate", "resume", "tune"]
