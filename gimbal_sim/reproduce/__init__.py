"""Reproducing Guo & Hong (Sensors 2019): one study per experiment, figures and a summary.

=========================  ===========================================================
module                     job
=========================  ===========================================================
:mod:`.paper`              every number the paper reports, under a stable id
:mod:`.results`            :class:`Comparison`, :class:`StudyResult`, figures
:mod:`.context`            :class:`StudyContext`: output folder, quick, seeded streams
:mod:`.records`            sensor records of a prescribed motion; the compared filters
:mod:`.loops`              closed-loop runs with swapped stages and per-gimbal gains
:mod:`.in_loop`            the filtering studies in the closed loop of the paper's Fig. 4
:mod:`.predictions`        DARE/Lyapunov and linear-filter predictions beside the variances
:mod:`.spectra`            Welch PSD in dB, largest reduction
:mod:`.timing`             cross-correlation lag, 63 % step time
:mod:`.summary`            ``summary.json`` and ``summary.md``
studies                    :data:`STUDIES` (name → module with ``run(ctx)``)
=========================  ===========================================================

:func:`reproduce` runs studies into an output folder written atomically;
``gimbal-sim reproduce`` and ``experiments/<study>.py`` call it.
"""

from __future__ import annotations

import importlib
import inspect
import time
from pathlib import Path
from types import ModuleType
from typing import Any

from tqdm.auto import tqdm

from gimbal_sim.outputs import atomic_output_dir
from gimbal_sim.reproduce.context import StudyContext
from gimbal_sim.reproduce.results import StudyResult
from gimbal_sim.reproduce.summary import versions, write_summary
from gimbal_sim.validation import SpecError, as_float, require_int

STUDIES = {
    "allan": "allan_study",
    "static": "static_filtering",
    "dynamic": "dynamic_filtering",
    "response": "response_speed",
    "closed_loop": "closed_loop",
    "disturbance": "disturbance",
    "gyro_error": "gyro_error",
}
"""Study name → module in this package; each has ``NAME``, ``TITLE`` and ``run(ctx, **params)``."""

PRESETS = ("paper-sim", "paper-experiment", "mpu6050", "ideal")


def study(name: str) -> ModuleType:
    """The module of study ``name``."""
    if name not in STUDIES:
        raise SpecError(f"study {name!r} is not known; allowed: {', '.join(STUDIES)}")
    return importlib.import_module(f"gimbal_sim.reproduce.{STUDIES[name]}")


def study_parameters(name: str) -> dict[str, type]:
    """The parameters study ``name`` declares (its ``run``'s keywords after ``ctx``) and types."""
    signature = inspect.signature(study(name).run, eval_str=True)
    return {p.name: p.annotation for p in list(signature.parameters.values())[1:]}


def check_parameters(
    parameters: dict[str, dict[str, Any]], names: list[str]
) -> dict[str, dict[str, Any]]:
    """``parameters`` (study → keyword → value) checked against what the studies declare.

    Every key must be one its study declares (:func:`study_parameters`), with a
    value of the declared type (a whole number for an int, a finite number for a
    float); a study that does not run (not in ``names``) may be given none, so
    that nothing is ignored silently. Returns the values as the declared types.
    """
    checked: dict[str, dict[str, Any]] = {}
    for name, values in parameters.items():
        declared = study_parameters(name)
        for key, value in values.items():
            where = f"--set {name}.{key}"
            kind = _declared_type(name, key, declared)
            if kind is int:
                value = require_int(where, value, -(2**63), 2**63 - 1)
            elif kind is float:
                value = as_float(where, value)
            checked.setdefault(name, {})[key] = value
        if values and name not in names:
            raise SpecError(
                f"--set {name}.{next(iter(values))}: study {name} does not run (studies: "
                f"{', '.join(names)}); add it to --only, or drop the --set"
            )
    return checked


def _declared_type(name: str, key: str, declared: dict[str, type]) -> type:
    """The declared type of study ``name``'s parameter ``key``; an error listing the keys."""
    if key not in declared:
        allowed = ", ".join(declared) or "none (it takes no parameters)"
        raise SpecError(
            f"--set {name}.{key}: study {name} has no parameter {key!r}; allowed: {allowed}"
        )
    return declared[key]


def reproduce(
    out: str | Path,
    *,
    only: list[str] | None = None,
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    parameters: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Run the studies (all, or ``only``) into the new folder ``out``; return summary.json.

    ``parameters`` maps a study name to keyword arguments of its ``run``
    (the values the paper lost). A progress bar runs over the studies (tqdm,
    quiet off a terminal).
    """
    names = list(STUDIES) if not only else only
    modules = [study(n) for n in names]
    parameters = check_parameters(parameters or {}, names)
    start = time.perf_counter()
    with atomic_output_dir(out) as work:
        results: list[StudyResult] = []
        timings = {}
        bar = tqdm(modules, desc="reproduce", unit="study", disable=not progress or None)
        for module in bar:
            bar.set_postfix_str(module.NAME)
            t0 = time.perf_counter()
            ctx = StudyContext(module.NAME, work, quick, seed, progress)
            results.append(module.run(ctx, **parameters.get(module.NAME, {})))
            timings[module.NAME] = time.perf_counter() - t0
        configuration = {
            "seed": seed,
            "quick": quick,
            "studies": names,
            "parameters": parameters,
            "presets": list(PRESETS),
            "versions": versions(),
            "study_seconds": timings,
            "elapsed_s": time.perf_counter() - start,
        }
        document = write_summary(work, results, configuration)
    return document


def parse_parameter(text: str) -> tuple[str, str, Any]:
    """``STUDY.KEY=VALUE`` → (study, key, value), the value read as the declared type."""
    try:
        target, raw = text.split("=", 1)
        name, key = target.split(".", 1)
    except ValueError:
        raise SpecError(f"--set {text!r}; allowed form: STUDY.KEY=VALUE") from None
    kind = _declared_type(name, key, study_parameters(name))
    if kind not in (int, float):
        return name, key, raw
    try:
        return name, key, kind(raw)
    except ValueError:
        wanted = "a whole number" if kind is int else "a number"
        raise SpecError(f"--set {text!r}: {raw!r} is not {wanted}, as {name}.{key} is") from None


__all__ = [
    "STUDIES",
    "StudyContext",
    "StudyResult",
    "check_parameters",
    "parse_parameter",
    "reproduce",
    "study",
    "study_parameters",
]
