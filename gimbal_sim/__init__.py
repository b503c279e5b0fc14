"""gimbal_sim: a MuJoCo two-axis stabilized gimbal with MEMS sensors, filters and rate control.

Importing the package registers every shipped scenario as a Gymnasium
environment, ``gimbal_sim/<Name>-v0`` (see :mod:`gimbal_sim.env`).
"""

import os

# Off-screen rendering picks its GL back end when mujoco is first imported:
# without a display, EGL is the one that works headless.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"

from gimbal_sim.env.registration import register_envs

register_envs()
