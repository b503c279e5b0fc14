"""Contract checks for stages, the ones the shipped stages pass: run them on your own.

>>> from gimbal_sim.testing import check_filter, check_controller
>>> check_filter(MyFilter)            # doctest: +SKIP
>>> check_controller(MyController)    # doctest: +SKIP

Each check builds fresh stages with ``make`` (a class, a zero-argument
factory, or an instance, which is deep-copied), feeds them a seeded synthetic
record, and raises :class:`ContractViolation` naming the first property that
fails:

- the stage has the methods of its protocol (:mod:`gimbal_sim.stages`);
- outputs have the documented shapes (rate and torque (B, 2), optional
  fields None or (B, 2), ``rejected`` None or (B,) bool) and are finite for
  finite input;
- **batch B equals B runs of batch 1**: B gimbals stepped together, with
  partial resets of some of them on the way, give bit for bit what B
  separate batch-1 stages give when fed the same inputs and reset at the
  same ticks (what a vector environment needs to equal single ones);
- a full reset starts over: the same inputs after a reset give the same outputs;
- (filters) a non-finite measurement in one gimbal is refused with an
  exception, or absorbed without poisoning that gimbal's later estimates.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any

import numpy as np

from gimbal_sim.filters.base import measurement_at, stack_estimates
from gimbal_sim.signals import Estimate, Measurement
from gimbal_sim.stages import Controller, Filter, protocol_methods
from gimbal_sim.units import STANDARD_GRAVITY

ESTIMATE_FIELDS = tuple(f.name for f in fields(Estimate) if f.name != "rejected")


class ContractViolation(AssertionError):
    """A stage breaks its contract; the message says which property and where."""


def synthetic_record(
    rng: np.random.Generator, batch: int, ticks: int, dt: float = 1e-3
) -> Measurement:
    """A plausible measurement record (B, T, ...): rates near 0.01 rad/s, the elevation
    pair near −g·sin(0.1) per member, encoders near 0.1 rad."""
    pairs = -STANDARD_GRAVITY * math.sin(0.1) / 2 + 0.05 * rng.standard_normal(
        (batch, ticks, 2, 2)
    )
    return Measurement(
        time=np.tile(np.arange(ticks) * dt, (batch, 1)),
        gyro=0.01 + 0.02 * rng.standard_normal((batch, ticks, 3)),
        accel_pairs=pairs,
        encoder=0.1 + 0.01 * rng.standard_normal((batch, ticks, 2)),
    )


def _factory(make: Any) -> Callable[[], Any]:
    if isinstance(make, type) or (callable(make) and not hasattr(make, "step")):
        return make
    return lambda: copy.deepcopy(make)


def _require_protocol(stage: Any, protocol: type) -> None:
    if not isinstance(stage, protocol):
        missing = [m for m in protocol_methods(protocol) if not callable(getattr(stage, m, None))]
        raise ContractViolation(
            f"{type(stage).__qualname__} is not a {protocol.__name__}: it lacks "
            f"{', '.join(missing)} (see gimbal_sim.stages)"
        )


def _row(record: Measurement, b: int) -> Measurement:
    return Measurement(*(getattr(record, f.name)[b : b + 1] for f in fields(Measurement)))


def _compare(name: str, got: np.ndarray, expected: np.ndarray, what: str) -> None:
    """Bit-for-bit equality (NaN where NaN), naming the first index that differs."""
    if got.shape != expected.shape:
        raise ContractViolation(f"{what}: {name} has shape {got.shape}, expected {expected.shape}")
    if not np.array_equal(got, expected, equal_nan=True):
        same = (got == expected) | (np.isnan(got) & np.isnan(expected))
        where = tuple(int(i) for i in np.argwhere(~same)[0])
        raise ContractViolation(
            f"{what}: {name} differs at index {where} (batch, tick, ...): {got[where]!r} "
            f"against {expected[where]!r}; a gimbal's output must not depend on the batch "
            "(beware BLAS products over the batch: their kernel depends on its size)"
        )


def _check_estimate(est: Any, batch: int, tick: int) -> None:
    if not isinstance(est, Estimate):
        raise ContractViolation(f"tick {tick}: step returned {type(est).__name__}, not Estimate")
    for name in ESTIMATE_FIELDS:
        value = getattr(est, name)
        if value is None:
            if name == "rate":
                raise ContractViolation(f"tick {tick}: Estimate.rate is None")
            continue
        if np.shape(value) != (batch, 2):
            raise ContractViolation(
                f"tick {tick}: Estimate.{name} has shape {np.shape(value)}, expected ({batch}, 2)"
            )
    if est.rejected is not None and (
        np.shape(est.rejected) != (batch,) or np.asarray(est.rejected).dtype != bool
    ):
        raise ContractViolation(
            f"tick {tick}: Estimate.rejected must be None or a bool array ({batch},)"
        )


def _run_filter(
    filt: Filter, record: Measurement, dt: float, resets: dict[int, np.ndarray]
) -> Estimate:
    batch, ticks = record.time.shape
    filt.reset(batch, dt)
    out = []
    for k in range(ticks):
        if k in resets:
            filt.reset(batch, dt, indices=resets[k])
        est = filt.step(measurement_at(record, k))
        _check_estimate(est, batch, k)
        out.append(est)
    return stack_estimates(out)


def check_filter(
    make: Any,
    *,
    batch: int = 16,
    ticks: int = 60,
    dt: float = 1e-3,
    seed: int = 0,
    record: Measurement | None = None,
    resets: dict[int, np.ndarray] | None = None,
) -> Estimate:
    """Check a filter against the contract of :class:`gimbal_sim.stages.Filter`.

    Parameters
    ----------
    make : class, zero-argument callable, or filter instance
        Builds a fresh filter (an instance is deep-copied for each use).
    batch, ticks, dt, seed
        Size and sample time of the synthetic record (see :func:`synthetic_record`).
    record : Measurement, optional
        Your own record (B, T, ...) instead; it may hold NaN.
    resets : dict tick → indices, optional
        Partial resets during the batched run (default: two, of three gimbals).

    Returns
    -------
    Estimate
        The batched run's estimates (B, T, ...), for further assertions.
    """
    build = _factory(make)
    _require_protocol(build(), Filter)
    if record is None:
        record = synthetic_record(np.random.default_rng(seed), batch, ticks, dt)
        record.gyro[batch // 3, ticks // 2, 1] = np.nan
    batch, ticks = record.time.shape
    if resets is None:
        resets = {ticks // 4: np.array([0, batch - 1]), ticks // 2: np.array([batch // 2])}
    together = _run_filter(build(), record, dt, resets)
    nan_rows = ~np.isfinite(record.gyro).all(axis=(1, 2))
    finite = together.rate[~nan_rows]
    if not np.isfinite(finite).all():
        raise ContractViolation("rate estimate is not finite for a finite record")
    singles = []
    for b in range(batch):
        mine = {k: np.array([0]) for k, idx in resets.items() if b in idx}
        singles.append(_run_filter(build(), _row(record, b), dt, mine))
    for name in (*ESTIMATE_FIELDS, "rejected"):
        got = getattr(together, name)
        if got is None:
            if any(getattr(s, name) is not None for s in singles):
                raise ContractViolation(f"batch {batch} gives {name} None, batch 1 does not")
            continue
        expected = np.concatenate([getattr(s, name) for s in singles])
        _compare(
            name,
            np.asarray(got, dtype=float),
            np.asarray(expected, dtype=float),
            f"batch {batch} against {batch} runs of batch 1",
        )
    again = _run_filter(build(), record, dt, resets)
    _compare("rate", again.rate, together.rate, "a second run after a full reset")
    # a NaN is refused or rejected; it must not poison the gimbal's later ticks
    for b in np.flatnonzero(nan_rows):
        last_bad = int(np.flatnonzero(~np.isfinite(record.gyro[b]).all(axis=1)).max())
        if last_bad + 1 < ticks and not np.isfinite(together.rate[b, last_bad + 1 :]).all():
            raise ContractViolation(
                f"a non-finite measurement of gimbal {b} at tick {last_bad} left its later "
                "rate estimates non-finite; refuse it (raise) or reject it (predict only)"
            )
    return together


def check_controller(
    make: Any,
    *,
    batch: int = 16,
    ticks: int = 60,
    dt: float = 1e-3,
    seed: int = 0,
    resets: dict[int, np.ndarray] | None = None,
) -> np.ndarray:
    """Check a controller against the contract of :class:`gimbal_sim.stages.Controller`.

    Commands, estimates (rate only) and encoders are drawn from ``seed``; the
    checks are those of the module docstring. Returns the batched torques
    (B, T, 2).
    """
    build = _factory(make)
    _require_protocol(build(), Controller)
    rng = np.random.default_rng(seed)
    record = synthetic_record(rng, batch, ticks, dt)
    command = 0.05 * rng.standard_normal((batch, ticks, 2))
    rate = record.gyro[..., [2, 1]]
    if resets is None:
        resets = {ticks // 4: np.array([0, batch - 1]), ticks // 2: np.array([batch // 2])}

    def run(controller: Controller, rows: slice, plan: dict[int, np.ndarray]) -> np.ndarray:
        n = rows.stop - rows.start
        controller.reset(n, dt)
        out = np.empty((n, ticks, 2))
        for k in range(ticks):
            if k in plan:
                controller.reset(n, dt, indices=plan[k])
            m = measurement_at(record, k)
            sub = Measurement(*(getattr(m, f.name)[rows] for f in fields(Measurement)))
            torque = np.asarray(
                controller.step(command[rows, k], Estimate(rate=rate[rows, k]), sub), dtype=float
            )
            if torque.shape != (n, 2):
                raise ContractViolation(
                    f"tick {k}: step returned shape {torque.shape}, expected ({n}, 2)"
                )
            if not np.isfinite(torque).all():
                raise ContractViolation(f"tick {k}: torque is not finite for finite inputs")
            out[:, k] = torque
        return out

    together = run(build(), slice(0, batch), resets)
    singles = np.concatenate(
        [
            run(
                build(),
                slice(b, b + 1),
                {k: np.array([0]) for k, idx in resets.items() if b in idx},
            )
            for b in range(batch)
        ]
    )
    _compare("torque", together, singles, f"batch {batch} against {batch} runs of batch 1")
    _compare(
        "torque",
        run(build(), slice(0, batch), resets),
        together,
        "a second run after a full reset",
    )
    return together


def _differs(a: Any, b: Any) -> str | None:
    """Why ``a`` and ``b`` are not the same value (type, dtype, shape or bits), or None."""
    a_arr, b_arr = np.asarray(a), np.asarray(b)
    if a_arr.dtype != b_arr.dtype or a_arr.shape != b_arr.shape:
        return f"{a_arr.dtype}{a_arr.shape} against {b_arr.dtype}{b_arr.shape}"
    if a_arr.dtype == object:
        return (
            None
            if all(_differs(x, y) is None for x, y in zip(a_arr, b_arr, strict=True))
            else "values"
        )
    if not np.array_equal(a_arr, b_arr, equal_nan=a_arr.dtype.kind in "fc"):
        same = a_arr == b_arr
        if a_arr.dtype.kind in "fc":
            same |= np.isnan(a_arr) & np.isnan(b_arr)
        index = tuple(int(i) for i in np.argwhere(~same)[0]) if same.ndim else ()
        return f"at index {index}: {a_arr[index]!r} against {b_arr[index]!r}"
    return None


def check_vector_env(
    vector_env: Any,
    make_single_env: Callable[[], Any],
    seed: int = 0,
    steps: int = 200,
    actions: Callable[[int], np.ndarray] | None = None,
) -> None:
    """Compare a vector environment with ``SyncVectorEnv`` of single ones, step by step.

    Both are reset with ``seed`` (environment i seeded ``seed + i``, as
    Gymnasium does) and stepped with the same actions for ``steps`` steps,
    across autoresets (next-step mode). Observations, rewards, terminations,
    truncations and every info key with its ``_key`` mask must be equal bit
    for bit, with the same dtypes. Raises :class:`ContractViolation` naming
    the first step, field and index that differ.

    Parameters
    ----------
    vector_env : gymnasium.vector.VectorEnv
        The environment under test (e.g. ``gymnasium.make_vec(id, N,
        vectorization_mode="vector_entry_point")``).
    make_single_env : callable
        Makes one single environment (e.g. ``lambda: gymnasium.make(id)``).
    actions : callable step → ndarray (N, ...), optional
        The actions of each step; by default uniform draws from a generator
        seeded with ``seed``, reaching 20 % beyond a Box's bounds.
    """
    import gymnasium

    n = vector_env.num_envs
    sync = gymnasium.vector.SyncVectorEnv([make_single_env for _ in range(n)])
    if actions is None:
        space = vector_env.action_space
        rng = np.random.default_rng(seed)

        def actions(step: int) -> np.ndarray:
            span = (space.high - space.low) * 0.6
            centre = (space.high + space.low) / 2
            return (centre + span * rng.uniform(-1, 1, space.shape)).astype(space.dtype)

    def compare(step: int, what: str, got: Any, expected: Any) -> None:
        why = _differs(got, expected)
        if why is not None:
            raise ContractViolation(f"step {step}: {what} differs from SyncVectorEnv {why}")

    def compare_infos(step: int, got: dict, expected: dict) -> None:
        if set(got) != set(expected):
            raise ContractViolation(
                f"step {step}: info keys {sorted(set(got) ^ set(expected))} are in one only"
            )
        for key in sorted(expected):
            compare(step, f"info[{key!r}]", got[key], expected[key])

    try:
        obs, info = vector_env.reset(seed=seed)
        ref_obs, ref_info = sync.reset(seed=seed)
        compare(0, "reset observation", obs, ref_obs)
        compare_infos(0, info, ref_info)
        for step in range(1, steps + 1):
            action = actions(step)
            got = vector_env.step(action)
            expected = sync.step(action)
            for what, a, b in zip(
                ("observation", "reward", "terminated", "truncated"), got, expected, strict=False
            ):
                compare(step, what, a, b)
            compare_infos(step, got[4], expected[4])
    finally:
        sync.close()
