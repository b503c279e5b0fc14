"""Index arrays as slices where they can be: a slice selects a view, an index array a copy."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def as_slice(index: Sequence[int] | np.ndarray) -> slice | np.ndarray:
    """``slice(i, i + n)`` for consecutive indices i, i + 1, …, i + n − 1; the indices else.

    Selecting or updating through a slice takes a fraction of the time of
    fancy indexing on small arrays (the per-tick case at batch 1), with the
    same elements.
    """
    index = np.asarray(index, dtype=int)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index
