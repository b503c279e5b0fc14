"""Test session set-up: a headless OpenGL back end, and two xdist workers by default.

mujoco picks its GL back end when it is first imported. Without a display the
suite sets EGL here, before any test module imports mujoco, so that every
renderer of a test (``mujoco.Renderer`` too, not only
``gimbal_sim.env.rendering.make_renderer``, which would choose EGL itself)
draws headless.

The suite's budget is 5 minutes on 2 cores, so a plain ``python -m pytest``
runs on two workers, a file kept on one worker (``--dist loadfile``: a file's
session fixtures, such as a local Ray cluster, start once). The options are
set here rather than in ``addopts`` so that ``-p no:xdist`` (where ``-n``
would be an unknown argument), ``-n 0``/``-n 4``, ``--pdb`` and a run of one
file (which ``loadfile`` would put on one worker anyway) work as pytest
alone would run them.
"""

import os

import pytest

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

DEFAULT_WORKERS = 2


def _selects_one_file(config: pytest.Config) -> bool:
    """Whether every command-line argument names the same file (``f.py`` or ``f.py::test``)."""
    files = {(config.invocation_params.dir / arg.split("::")[0]).resolve() for arg in config.args}
    return len(files) == 1 and next(iter(files)).is_file()


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config: pytest.Config) -> None:
    # Runs before xdist's own (also tryfirst) pytest_cmdline_main, which turns
    # numprocesses into worker specs: a later-registered plugin (this initial
    # conftest) is called first among tryfirst implementations.
    if (
        not config.pluginmanager.hasplugin("xdist")  # -p no:xdist, or xdist not installed
        or hasattr(config, "workerinput")  # a worker: it must not start workers of its own
        or config.option.numprocesses is not None  # the user chose -n
        or config.option.dist != "no"  # the user chose a distribution (with --tx)
        or config.option.usepdb  # pdb needs the tests in this process
        or _selects_one_file(config)
    ):
        return
    config.option.numprocesses = DEFAULT_WORKERS
    config.option.dist = "loadfile"
