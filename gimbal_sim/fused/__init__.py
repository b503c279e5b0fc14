"""A compiled fast path for one control tick of the shipped stages (optional, numba).

At batch 1 a :meth:`ClosedLoop.step <gimbal_sim.loop.ClosedLoop.step>` is a
few hundred small NumPy calls. :class:`FusedTick` runs the same tick as two
numba kernels (:mod:`gimbal_sim.fused._kernels`) around the plant's
``mj_step`` loop:

1. before the physics: carrier reference and servo controls into the plant's
   control buffer;
2. ``mj_step`` of every gimbal (the plant's own Python loop);
3. after the physics: divergence check, truth, sensors → Kalman filter →
   rate controller.

A loop built with ``LoopSpec(fused=True)`` (a scenario's ``fused = true``,
``gymnasium.make(id, fused=True)``, ``gimbal-sim run --fused``) steps
through it; an environment over such a loop also takes its observation and
reward from one kernel call (:class:`FusedOutcome`).

The kernels read and write the stages' own arrays in place (sensor filter
states and tick counters, noise-stream buffers, filter state and ages,
controller integral, derivative and previous signal, the loop's torque), so
a general-path tick may follow a fused one, or precede it, at any time.
A noise buffer that needs a refill is refilled first, by the stream itself,
so the draws are those of the general path. What the kernels do not handle
goes to the stages' Python code (:meth:`ClosedLoop.general_step
<gimbal_sim.loop.ClosedLoop.general_step>`, or the rest of the tick after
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
process compiles the kernels, about 10 s, or loads numba's cache of them
(``cache=True``; next to the kernel modules, or in numba's user-wide cache where
that is read-only), about 0.3 s. A tick at batch 1 is then about 5× faster
than the general path; at 16 gimbals about 1.5×; from 256 on, none (the
physics, one gimbal after another, sets the pace, and NumPy's vectorized
stages cost no more per gimbal than the kernels' rows).

numba is imported on first use only.
"""

from gimbal_sim.fused._numba import numba_available
from gimbal_sim.fused.outcome import FusedOutcome
from gimbal_sim.fused.tick import FusedTick

__all__ = ["FusedOutcome", "FusedTick", "numba_available"]
