"""The plant: the MuJoCo gimbal, what is built into its model, and the truth it reports.

=====================  ==========================================================
module                 holds
=====================  ==========================================================
:mod:`.gimbal_plant`   :class:`GimbalPlant`, B gimbals stepped side by side
:mod:`.model`          :class:`GimbalParameters`, loading and editing the MJCF
:mod:`.truth`          the true signals (:class:`~gimbal_sim.signals.PlantTruth`)
:mod:`.friction`       Stribeck friction without creep (MuJoCo noslip)
:mod:`.drive`          the motor drive (torque source or MuJoCo ``dcmotor``)
:mod:`.compliance`     a structural mode per axis (two-inertia compliant joint)
:mod:`.kinematics`     carrier angular velocity and rotation, stabilizing rates
=====================  ==========================================================
"""

from gimbal_sim.plant.gimbal_plant import GimbalPlant, SimulationDiverged
from gimbal_sim.plant.model import GimbalParameters, PlantVariation, load_model

__all__ = ["GimbalParameters", "GimbalPlant", "PlantVariation", "SimulationDiverged", "load_model"]
