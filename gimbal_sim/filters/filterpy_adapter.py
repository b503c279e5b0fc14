"""Plug filterpy filter objects into the filter stage, one object per batch element."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from gimbal_sim.filters.base import FilterBase, check_geometry
from gimbal_sim.filters.kalman import FusionKalmanSpec, FusionLayout, fusion_model
from gimbal_sim.signals import Estimate, Measurement, SensorGeometry

Factory = Callable[[float, SensorGeometry], Any]
ToMeasurement = Callable[[Measurement], np.ndarray]
ToEstimate = Callable[[np.ndarray], Estimate]
Advance = Callable[[Any, np.ndarray | None], None]


def predict_update(obj: Any, z: np.ndarray | None) -> None:
    """``obj.predict()`` then ``obj.update(z)``; filterpy's update does nothing for None."""
    obj.predict()
    obj.update(z)


class FilterPyAdapter(FilterBase):
    """A batch of filterpy filters behind the :class:`~gimbal_sim.filters.base.Filter` protocol.

    Each tick, for every batch element b: ``advance(objects[b], z[b])`` with
    z = ``to_measurement(measurement)`` (B, dim_z), or ``advance(objects[b],
    None)`` where z[b] is not finite (the element is then flagged rejected, or
    :class:`~gimbal_sim.filters.base.NonFiniteMeasurementError` is raised with
    ``on_nonfinite="raise"``); then the estimate is ``to_estimate(x)`` with x
    (B, dim_x) the objects' ``x`` stacked (flattened).

    Parameters
    ----------
    factory : callable (dt, geometry) -> filter, optional
        Makes one filterpy object (KalmanFilter, UnscentedKalmanFilter, …) for
        one batch element; called B times at a full reset and once per reset
        element at a partial one. If None, a ``filterpy.kalman.KalmanFilter``
        on the model of ``FusionKalmanFilter(spec, gyro, accelerometer)``
        (:meth:`FusionModel.filterpy_filter`), and ``to_measurement`` and
        ``to_estimate`` default to that filter's layout
        (:class:`~gimbal_sim.filters.kalman.FusionLayout`).
    to_measurement : callable (Measurement) -> ndarray (B, dim_z), optional
        Required with a factory of your own.
    to_estimate : callable (ndarray (B, dim_x)) -> Estimate, optional
        Required with a factory of your own. Its ``rejected`` is replaced by
        the adapter's flags.
    advance : callable (filter, z or None) -> None
        One tick of one object; :func:`predict_update` by default (an
        ExtendedKalmanFilter, whose update needs Jacobians, wants its own).
    spec, gyro, accelerometer
        Only for the default factory (see :class:`FusionKalmanFilter`).
    geometry : SensorGeometry, optional
        Pair distances and gravity the filter assumes, passed to the factory
        (:data:`~gimbal_sim.signals.NOMINAL_GEOMETRY` by default).
    on_nonfinite : {"skip", "raise"}
    """

    def __init__(
        self,
        factory: Factory | None = None,
        to_measurement: ToMeasurement | None = None,
        to_estimate: ToEstimate | None = None,
        advance: Advance = predict_update,
        *,
        spec: FusionKalmanSpec | None = None,
        gyro: Any = None,
        accelerometer: Any = None,
        geometry: SensorGeometry | None = None,
        on_nonfinite: str = "skip",
    ) -> None:
        super().__init__(on_nonfinite)
        self.geometry = check_geometry(geometry)
        if factory is not None and (to_measurement is None or to_estimate is None):
            raise TypeError("with a factory of your own, give to_measurement and to_estimate")
        self._factory, self._to_measurement, self._to_estimate = (
            factory,
            to_measurement,
            to_estimate,
        )
        self.advance = advance
        self._fusion_spec = spec or FusionKalmanSpec()
        self._sensors = (gyro, accelerometer)
        self.objects: list[Any] = []

    def _setup(self, batch, dt) -> None:
        if self._factory is None:
            model = fusion_model(self._fusion_spec, dt, self.geometry, *self._sensors)
            layout = FusionLayout(model, self.geometry)

            def fusion_factory(dt: float, geometry: SensorGeometry) -> Any:
                return model.filterpy_filter()

            self.factory: Factory = fusion_factory
            self.to_measurement = self._to_measurement or layout.measurement_vector
            self.to_estimate = self._to_estimate or layout.estimate
        else:
            self.factory = self._factory
            self.to_measurement, self.to_estimate = self._to_measurement, self._to_estimate
        self.objects = [None] * batch

    def _reset_elements(self, indices: np.ndarray | None) -> None:
        rows = range(self.batch) if indices is None else indices
        for b in rows:
            self.objects[b] = self.factory(self.dt, self.geometry)

    def step(self, measurement: Measurement) -> Estimate:
        self._check(measurement)
        z = np.asarray(self.to_measurement(measurement), dtype=float)
        rejected = self._screen(z.reshape(self.batch, -1))
        for obj, z_b, bad in zip(self.objects, z, rejected, strict=True):
            self.advance(obj, None if bad else z_b)
        x = np.stack([np.ravel(obj.x) for obj in self.objects])
        return dataclasses.replace(self.to_estimate(x), rejected=rejected)
