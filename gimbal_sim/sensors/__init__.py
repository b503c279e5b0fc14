"""Sensor error models: MEMS gyroscope and accelerometers, and the sensor stage of the loop.

======================================  ==============================================
:class:`GyroSpec`,                      the error terms (SI, every default 0 = absent),
:class:`AccelerometerSpec`              readable from TOML in datasheet units
:func:`spec_from_datasheet`             a spec from datasheet-unit keys
:class:`SensorSuiteSpec`                gyro + pair accelerometers + encoders
:func:`load_preset`                     a shipped preset (``mpu6050``, ``paper-sim``, ...)
:class:`GyroModel`,                     batch-first models stepped per physics tick
:class:`AccelerometerModel`
:class:`SensorSuite`                    ``PlantTruth`` → ``Measurement``
:func:`simulate_static`                 a long static record without physics
======================================  ==============================================
"""

from gimbal_sim.sensors.datasheet import (
    DATASHEET_KEYS,
    DATASHEET_OUTPUT_KEYS,
    datasheet_values,
    spec_from_datasheet,
    to_datasheet,
)
from gimbal_sim.sensors.models import AccelerometerModel, GyroModel, simulate_static
from gimbal_sim.sensors.spec import ALLAN_TERMS, AccelerometerSpec, GyroSpec
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.sensors.suite_spec import SensorSuiteSpec, available_presets, load_preset

__all__ = [
    "ALLAN_TERMS",
    "DATASHEET_KEYS",
    "DATASHEET_OUTPUT_KEYS",
    "AccelerometerModel",
    "AccelerometerSpec",
    "GyroModel",
    "GyroSpec",
    "SensorSuite",
    "SensorSuiteSpec",
    "available_presets",
    "datasheet_values",
    "load_preset",
    "simulate_static",
    "spec_from_datasheet",
    "to_datasheet",
]
