"""Kernel states stored once (gimbal_sim.fused.stored): what a compiled function reads
and writes through the stored value is the owners' live arrays, and closing it gives
back every reference it held.

The stored value here is a plain tuple, not a NamedTuple of this module: the package's
cached kernels keep every signature they were compiled for in one index per kernel,
which another process must unpickle, and this module is not importable there.
"""

from __future__ import annotations

import sys

import numpy as np

from gimbal_sim.fused.stored import StoredState, entry_point, load
from gimbal_sim.kernels import kernel


@kernel
def _scale_in_place(address, witness, factor):
    values, scale, extra = load(address, witness)
    for i in range(values.size):
        values[i] *= scale * factor
    extra[0] += 1
    return values.sum()


def test_a_stored_value_is_the_owners_arrays_and_is_released_on_close():
    values, extra = np.arange(4.0), np.zeros(1, dtype=np.int64)
    before = sys.getrefcount(values), sys.getrefcount(extra)
    stored = StoredState((values, 2.0, extra))
    run = entry_point(_scale_in_place, stored, 1.5)
    total = run(stored.address, stored.witness, 1.5)
    # written through the stored value into the owners' arrays: 3 × (0, 1, 2, 3)
    np.testing.assert_array_equal(values, [0.0, 3.0, 6.0, 9.0])
    assert total == 18.0 and extra[0] == 1
    run(stored.address, stored.witness, 1.0)
    np.testing.assert_array_equal(values, [0.0, 6.0, 12.0, 18.0])
    stored.close()
    stored.close()  # once only
    del stored, run
    assert (sys.getrefcount(values), sys.getrefcount(extra)) == before
