"""gimbal_sim: a MuJoCo two-axis stabilized gimbal with MEMS sensors, filters and rate control.

Importing the package registers every shipped scenario as a Gymnasium
environment, ``gimbal_sim/<Name>-v0`` (see :mod:`gimbal_sim.env`).
"""

__version__ = "0.1.0"

from gimbal_sim.env.registration import register_envs

register_envs()
