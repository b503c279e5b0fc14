"""A compiled tick engine: the stages' own row kernels composed into one tick (numba).

At batch 1 a :meth:`ClosedLoop.step <gimbal_sim.loop.ClosedLoop.step>` on the
general engine (:class:`~gimbal_sim.engine.GeneralTick`) is one Python call into
each stage's compiled kernels per stage and physics step, plus the Python
around them. :class:`FusedTick`, a :class:`~gimbal_sim.loop.TickEngine`,
calls the same kernels (:mod:`gimbal_sim.kernels`: each stage's per-row
function, reached through the stage's ``kernel_state()``) composed into a few
compiled calls around the plant's ``mj_step`` of its batch
(:mod:`gimbal_sim.fused.composed`):

1. before each physics step: the carrier profile's reference and the plant's
   servo and motor controls;
2. ``mj_step`` of every gimbal (the plant's, on threads: :mod:`gimbal_sim.plant.threads`);
3. after each: the plant's divergence check and truth, the sensors; after the
   last of a tick also the filter, the rate command and the controller.

A loop built with ``LoopSpec(fused=True)`` (a scenario's ``fused = true``,
``gymnasium.make(id, fused=True)``, ``gimbal-sim run --fused``) has it as its
engine (the scenario injects it; this package builds on :mod:`gimbal_sim.loop`,
never the other way round). An environment's observation, reward and info come
from one row kernel on either engine (:mod:`gimbal_sim.env.outcome`).

The kernels read and write the stages' own live arrays, so a general tick may
follow a fused one, or precede it, at any time, and both give the same tick
bit for bit (``tests/test_fused.py``). What a stage's kernel hands over goes to
the general engine from where it stopped (a whole tick, the rest of its
physics steps, or its end after the sensors): a control beyond MuJoCo's
bound, a diverged gimbal, a measurement a filter refuses, a non-finite
controller input. A stage without kernels (a user's own, named by class) is
refused when the loop is built (:meth:`FusedTick.refusal`).

Every row is computed alone, in the same order, whatever the batch and
whichever rows were reset: gimbal i of a batch equals a batch-1 loop of it
bit for bit, as on the general path.

The stages' states are stored once per reset (:mod:`gimbal_sim.fused.stored`),
and each composed kernel is called through its compiled entry with the stored
state's address: numba would otherwise unbox every array of every state at
every call, several times the tick's arithmetic. After a tick the kernels ran
whole, its outputs stay in the stored buffers (:meth:`FusedTick.advance`), where
an environment's outcome kernel reads them; :meth:`FusedTick.step` copies them
into the :class:`~gimbal_sim.loop.Tick` it returns.

What it costs (``gimbal-sim bench``): the first fused tick in a process
compiles the composition for the loop's stage classes, or loads it from the
kernel cache (:mod:`gimbal_sim.kernels`).
"""

from gimbal_sim.fused.tick import FusedRefusal, FusedTick

__all__ = ["FusedRefusal", "FusedTick"]
