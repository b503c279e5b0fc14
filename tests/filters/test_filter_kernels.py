"""The filters' row kernels (gimbal_sim.filters.base's contract) against independent references:
the fusion update against filterpy's KalmanFilter with the same matrices, the low-pass
against scipy.signal.lfilter; a batch equals its rows run alone, bit for bit; a refused
measurement or an unbuilt gain changes nothing."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest
from filter_cases import DT, GEOMETRY, kalman_spec
from filterpy.kalman import KalmanFilter
from scipy import signal

from gimbal_sim.filters import (
    ComplementaryFilter,
    ComplementarySpec,
    ForwardLinearPredictor,
    ForwardLinearPredictorSpec,
    FusionKalmanFilter,
    FusionKalmanSpec,
    LowPassFilter,
    LowPassSpec,
    NonFiniteMeasurementError,
    PassThrough,
    PassThroughSpec,
    measurement_at,
)
from gimbal_sim.filters.base import filter_rows
from gimbal_sim.filters.kalman.schedule import ScheduleCache
from gimbal_sim.kernels import HAND_OVER, OK
from gimbal_sim.signals import Measurement
from gimbal_sim.testing import synthetic_record

KALMAN = kalman_spec(1e-9)  # the schedule's gains equal the exact ones to 1e-9·max|K∞|
KALMAN_FREEZING = kalman_spec(1e-2)


def _filters(on_nonfinite: str = "skip") -> dict[str, object]:
    kalman = FusionKalmanSpec(**{**KALMAN_FREEZING.__dict__, "on_nonfinite": on_nonfinite})
    return {
        "passthrough": PassThrough(PassThroughSpec(on_nonfinite=on_nonfinite)),
        "lowpass": LowPassFilter(
            LowPassSpec(initial_state="first_sample", on_nonfinite=on_nonfinite)
        ),
        "complementary": ComplementaryFilter(
            ComplementarySpec(rate_crossover_hz=5.0, on_nonfinite=on_nonfinite), GEOMETRY
        ),
        "flp": ForwardLinearPredictor(
            ForwardLinearPredictorSpec(order=8, on_nonfinite=on_nonfinite)
        ),
        "lms": ForwardLinearPredictor(
            ForwardLinearPredictorSpec(
                # rates beyond the bound (about 1 %) are rejected like non-finite ones
                order=8,
                variant="lms",
                step_size=10.0,
                input_bound=0.05,
                on_nonfinite=on_nonfinite,
            )
        ),
        "kalman": FusionKalmanFilter(kalman, geometry=GEOMETRY, schedules=ScheduleCache()),
    }


def test_fusion_rows_equal_filterpy_with_the_same_matrices_at_every_age():
    """Each gimbal (reset at a tick of its own, so the batch holds several ages) follows a
    filterpy KalmanFilter of the model's A, C, Q, R, P0, x0 to the schedule's tolerance."""
    batch, ticks = 3, 400
    record = synthetic_record(np.random.default_rng(1), batch, ticks)
    filt = FusionKalmanFilter(KALMAN, geometry=GEOMETRY, schedules=ScheduleCache())
    filt.reset(batch, DT)
    model = filt.model
    starts = (0, 37, 150)
    twins: list[KalmanFilter | None] = [None] * batch
    worst = 0.0
    for k in range(ticks):
        restart = np.array([b for b in range(batch) if starts[b] == k and k > 0])
        if restart.size:
            filt.reset(batch, DT, restart)
        tick = measurement_at(record, k)
        estimate = filt.step(tick)
        z = filt.layout.measurement_vector(tick)
        for b in range(batch):
            if k == starts[b]:
                twins[b] = KalmanFilter(dim_x=model.A.shape[0], dim_z=model.C.shape[0])
                twins[b].F, twins[b].H = model.A, model.C
                twins[b].Q, twins[b].R = model.Q, model.R
                twins[b].x, twins[b].P = model.x0[:, None].copy(), model.P0.copy()
            if twins[b] is None:
                continue
            twins[b].predict()
            twins[b].update(z[b][:, None])
            scale = np.abs(twins[b].x).max() + 1.0
            worst = max(worst, np.abs(filt.state[b] - twins[b].x[:, 0]).max() / scale)
        assert not estimate.rejected.any()
    assert filt.ages.tolist() == [ticks - s for s in starts]
    assert worst < 1e-7


def test_lowpass_rows_equal_scipy_lfilter():
    """Order 2 from zero state: the sections' recursion is lfilter of butter's (b, a)."""
    record = synthetic_record(np.random.default_rng(2), 2, 500)
    filt = LowPassFilter(LowPassSpec(order=2, cutoff_hz=20.0))
    filt.reset(2, DT)
    rates = np.stack([filt.step(measurement_at(record, k)).rate for k in range(500)], axis=1)
    b, a = signal.butter(2, 20.0, fs=1.0 / DT)
    expected = signal.lfilter(b, a, record.gyro[:, :, (2, 1)], axis=1)
    np.testing.assert_allclose(rates, expected, rtol=1e-9, atol=1e-15)


def _row(record: Measurement, b: int) -> Measurement:
    return Measurement(**{f.name: getattr(record, f.name)[b : b + 1] for f in fields(record)})


@pytest.mark.parametrize("name", list(_filters()))
def test_a_batch_equals_its_rows_alone_bit_for_bit(name):
    """filter_rows on B gimbals (one fed NaN for a while) gives what each gimbal's own
    batch-1 filter gives, bit for bit."""
    batch, ticks = 4, 300
    record = synthetic_record(np.random.default_rng(3), batch, ticks)
    record.gyro[2, 40:45] = np.nan
    record.accel_pairs[1, 60, 1, 0] = np.inf
    together = _filters()[name]
    together.reset(batch, DT)
    alone = [_filters()[name] for _ in range(batch)]
    for filt in alone:
        filt.reset(1, DT)
    for k in range(ticks):
        tick = measurement_at(record, k)
        whole = together.step(tick)
        for b, filt in enumerate(alone):
            row = filt.step(measurement_at(_row(record, b), k))
            np.testing.assert_array_equal(whole.rate[b], row.rate[0])
            assert whole.rejected[b] == row.rejected[0]
            if whole.angle is not None:
                np.testing.assert_array_equal(whole.angle[b], row.angle[0])


# (the LMS variant also refuses rates beyond its bound, which this record has)
@pytest.mark.parametrize("name", [name for name in _filters() if name != "lms"])
def test_a_refused_measurement_changes_no_state(name):
    """on_nonfinite = "raise": one non-finite row raises before any row's state changes."""
    record = synthetic_record(np.random.default_rng(4), 3, 20)
    filt = _filters("raise")[name]
    filt.reset(3, DT)
    for k in range(10):
        filt.step(measurement_at(record, k))
    # the scratch rows (work) are the kernels' own; every other array must stay as it is
    before = _live_arrays(filt.kernel_state())
    bad = measurement_at(record, 10)
    bad.gyro[2] = np.nan
    with pytest.raises(NonFiniteMeasurementError, match=r"\[2\]"):
        filt.step(bad)
    after = _live_arrays(filt.kernel_state())
    assert before.keys() == after.keys()
    for field, old in before.items():
        np.testing.assert_array_equal(after[field], old, err_msg=field)


def _live_arrays(state) -> dict[str, np.ndarray]:
    return {
        field: np.copy(value)
        for field, value in zip(state._fields, state, strict=True)
        if isinstance(value, np.ndarray) and field != "work"
    }


def test_fusion_row_hands_over_beyond_the_built_schedule():
    """A row older than the schedule's table returns HAND_OVER and changes nothing;
    extend_schedule builds the table so that the same call succeeds."""
    filt = FusionKalmanFilter(KALMAN, geometry=GEOMETRY, schedules=ScheduleCache())
    filt.reset(2, DT)
    state = filt.kernel_state()
    built = state.gains.built_through
    state.age[0] = built + 1
    x = state.x.copy()
    tick = measurement_at(synthetic_record(np.random.default_rng(5), 2, 1), 0)
    gyro, pairs = np.ascontiguousarray(tick.gyro), np.ascontiguousarray(tick.accel_pairs)
    estimate, rejected = np.empty((2, 2 * len(filt.fields))), np.empty(2, dtype=bool)
    assert filter_rows(state, gyro, pairs, estimate, rejected) == HAND_OVER
    np.testing.assert_array_equal(state.x, x)
    assert state.age.tolist() == [built + 1, 0]
    state = filt.extend_schedule(built + 1)
    assert state.gains.built_through > built
    assert filter_rows(state, gyro, pairs, estimate, rejected) == OK
    assert state.age.tolist() == [built + 2, 1]
