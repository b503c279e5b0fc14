"""A compiled tick engine for the shipped stages (numba).

At batch 1 a :meth:`ClosedLoop.step <gimbal_sim.loop.ClosedLoop.step>` is a
few hundred small NumPy calls. :class:`FusedTick`, a
:class:`~gimbal_sim.loop.TickEngine`, runs the same tick as two compiled
kernels (:mod:`gimbal_sim.fused.composed`) around the plant's ``mj_step``
loop:

1. before the physics: carrier reference and servo controls into the plant's
   control buffer;
2. ``mj_step`` of every gimbal (the plant's own Python loop);
3. after the physics: divergence check, truth, sensors → Kalman filter →
   rate controller.

A loop built with ``LoopSpec(fused=True)`` (a scenario's ``fused = true``,
``gymnasium.make(id, fused=True)``, ``gimbal-sim run --fused``) has it as its
engine (the scenario injects it; this package builds on :mod:`gimbal_sim.loop`,
never the other way round); an environment over such a loop also takes its observation and
reward from one kernel call (:class:`FusedOutcome`).

The kernels read and write the stages' own arrays in place (sensor filter
states and tick counters, noise-stream buffers, filter state and ages,
controller integral, derivative and previous signal, the loop's torque), so
a general-path tick may follow a fused one, or precede it, at any time.
A noise buffer that needs a refill is refilled first, by the stream itself,
so the draws are those of the general path. What the kernels do not handle
goes to the stages' Python code (the general engine it builds on,
:class:`~gimbal_sim.loop.GeneralTick`: a whole tick, or the rest of it after
the physics): a control beyond MuJoCo's bound, a diverged gimbal, a
non-finite measurement or controller input. A stage or option the kernels do
not implement is refused when the loop is built (:meth:`FusedTick.refusal`).

Every row is computed alone, in the same order, whatever the batch and
whichever rows were reset: gimbal i of a batch equals a batch-1 loop of it
bit for bit, as on the general path.

The kernels compute what the stages compute, in the same order; where they
differ is in the last bit: libm's sin, cos, asin and atan2 against NumPy's
SIMD ones, and sequential sums against BLAS's small products.
``tests/test_fused.py`` holds them bit for bit to the general path with
those operations swapped, and to 1e-10 relative as shipped.

What it costs and gains (``gimbal-sim bench``): the first fused tick in a
process compiles the kernels, about 10 s, or loads them from the kernel cache
(:mod:`gimbal_sim.kernels`), about 0.3 s. A tick at batch 1 is then about 5× faster
than the general path; at 16 gimbals about 1.5×; from 256 on, none (the
physics, one gimbal after another, sets the pace, and NumPy's vectorized
stages cost no more per gimbal than the kernels' rows).
"""

from gimbal_sim.fused.outcome import FusedOutcome
from gimbal_sim.fused.tick import FusedRefusal, FusedTick

__all__ = ["FusedOutcome", "FusedRefusal", "FusedTick"]
