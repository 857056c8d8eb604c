"""HDF5's byte shuffle, compiled (imports numba; used by :mod:`.hdf5io` where numba is loaded).

The same bytes as numpy's transpose in :func:`tetherdrag_cli.io.hdf5io.shuffle_bytes`. Every
loop runs over the elements with the byte index outside, so that it reads or writes one
stream at a time and LLVM vectorises it; 8-byte elements are loaded whole and split with
shifts (about 5 GB/s one way and 4 GB/s back on this machine, against 0.5 GB/s for the loop
with the byte index inside and 2.8 GB/s for numpy's transpose).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def shuffle_into(source, target, itemsize):  # pragma: no cover - compiled
    """``target[k n + i] = source[i itemsize + k]``: byte ``k`` of every element, then ``k + 1``."""
    n = source.shape[0] // itemsize
    for k in range(itemsize):
        o = k * n
        for i in range(n):
            target[o + i] = source[i * itemsize + k]


@numba.njit(cache=True, nogil=True)
def unshuffle_into(source, target, itemsize):  # pragma: no cover - compiled
    """The inverse of :func:`shuffle_into`."""
    n = source.shape[0] // itemsize
    for k in range(itemsize):
        o = k * n
        for i in range(n):
            target[i * itemsize + k] = source[o + i]


@numba.njit(cache=True, nogil=True)
def shuffle8_into(source, target):  # pragma: no cover - compiled
    """:func:`shuffle_into` of ``n`` 8-byte elements given as ``uint64`` into ``8 n`` bytes
    (little-endian: byte ``k`` is bits ``8 k`` to ``8 k + 7``)."""
    n = source.shape[0]
    for k in range(8):
        s = np.uint64(8 * k)
        o = k * n
        for i in range(n):
            target[o + i] = np.uint8((source[i] >> s) & np.uint64(0xFF))


@numba.njit(cache=True, nogil=True)
def unshuffle8_into(source, target):  # pragma: no cover - compiled
    """The inverse of :func:`shuffle8_into`: ``8 n`` shuffled bytes into ``n`` ``uint64``."""
    n = target.shape[0]
    for i in range(n):
        target[i] = np.uint64(source[i])
    for k in range(1, 8):
        s = np.uint64(8 * k)
        o = k * n
        for i in range(n):
            target[i] |= np.uint64(source[o + i]) << s


def warm_up() -> None:
    """Load (or compile) the functions now."""
    data = np.arange(16, dtype=np.uint8)
    out = np.empty_like(data)
    shuffle_into(data, out, 8)
    unshuffle_into(out, data, 8)
    words = np.arange(2, dtype=np.uint64)
    shuffle8_into(words, out)
    unshuffle8_into(out, words)
