"""HDF5's byte shuffle, compiled (imports numba; used by :mod:`.hdf5io` where numba is loaded).

The same bytes as numpy's transpose in :func:`tetherdrag_cli.io.hdf5io.shuffle_bytes`, about
five times faster, so that shuffling stops costing as much as deflating.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def shuffle_into(source, target, itemsize):  # pragma: no cover - compiled
    """``target[k n + i] = source[i itemsize + k]``: byte ``k`` of every element, then ``k + 1``."""
    n = source.shape[0] // itemsize
    for i in range(n):
        for k in range(itemsize):
            target[k * n + i] = source[i * itemsize + k]


@numba.njit(cache=True, nogil=True)
def unshuffle_into(source, target, itemsize):  # pragma: no cover - compiled
    """The inverse of :func:`shuffle_into`."""
    n = source.shape[0] // itemsize
    for i in range(n):
        for k in range(itemsize):
            target[i * itemsize + k] = source[k * n + i]


def warm_up() -> None:
    """Load (or compile) both functions now."""
    data = np.arange(16, dtype=np.uint8)
    out = np.empty_like(data)
    shuffle_into(data, out, 8)
    unshuffle_into(out, data, 8)
