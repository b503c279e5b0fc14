"""Test session set-up: a headless OpenGL back end before anything imports mujoco.

mujoco picks its GL back end when it is first imported; ``import gimbal_sim``
sets EGL when there is no display, but a test module that imports mujoco
first (on an xdist worker, whichever file comes first) would leave GLFW in
place and the rendering tests would fail for want of a display.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
