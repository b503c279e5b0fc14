"""The benchmark harness of gimbal_sim: what a tick costs, stage by stage, against the floors.

Run from a source checkout as ``python -m benchmarks [options]`` or, with the
package installed from the checkout (``python -m pip install -e .``), as
``gimbal-sim bench [options]``: the same options (parsed by
:mod:`gimbal_sim.commands.bench`) and the same ``bench.json``. This folder is
not part of the installed package.

=======================  ===========================================================
module                   what it times
=======================  ===========================================================
:mod:`.filters`          each filter's step at each batch size, the fusion Kalman
                         filter's transient, frozen and first-reset costs, and
                         filterpy on the same model
:mod:`.stages`           a closed-loop tick of the default scenario and each of its
                         stages; every shipped sensor preset, controller and profile
:mod:`.floors`           the physics floors: a bare ``mj_step`` loop and
                         ``mujoco.rollout`` replaying a scenario's own physics
:mod:`.environments`     ``env.step``, the vector environments, Gymnasium's wrappers
                         and ``InvertedPendulum-v5`` against those floors; calls per
                         step, peak memory, the fused tick's start-up
:mod:`.timing`           how a row is timed (the median of blocks) and printed
:mod:`.run`              the whole run: ``bench.json`` and the printed tables
=======================  ===========================================================

Every stage is timed through its public interface only. Each result is the
median of ``--repeat`` timed blocks, on whatever else the machine is running:
read the ratios, each from one run, not the digits.
"""
