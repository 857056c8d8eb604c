"""HDF5's byte shuffle, compiled (imports numba; used by :mod:`.hdf5io` where numba is loaded).

The same bytes as numpy's transpose in :func:`tetherdrag_cli.io.hdf5_codec.shuffle_bytes`. Every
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


#: What :func:`build_entry`'s function does, by its ``mode`` argument.
SHUFFLE, UNSHUFFLE, SHUFFLE8, UNSHUFFLE8 = 0, 1, 2, 3


def build_entry():  # type: ignore[no-untyped-def]
    """The four functions as one C function (a numba ``cfunc``), compiled now:
    ``entry(mode, n, itemsize, source, target)`` on ``n`` elements of ``itemsize`` bytes, the
    pointers given as bytes (``SHUFFLE``, ``UNSHUFFLE``) or as ``uint64`` (the source of
    ``SHUFFLE8``, the target of ``UNSHUFFLE8``); see :mod:`tetherdrag_cli.system.compiled`."""
    from numba import carray, types

    u8 = types.CPointer(types.uint8)
    u64 = types.CPointer(types.uint64)
    signature = types.void(types.int64, types.int64, types.int64, u8, u8, u64, u64)

    def entry(mode, n, itemsize, source, target, source64, target64):  # pragma: no cover - compiled
        if mode == SHUFFLE:
            shuffle_into(carray(source, (n * itemsize,)), carray(target, (n * itemsize,)), itemsize)
        elif mode == UNSHUFFLE:
            unshuffle_into(carray(source, (n * itemsize,)), carray(target, (n * itemsize,)), itemsize)
        elif mode == SHUFFLE8:
            shuffle8_into(carray(source64, (n,)), carray(target, (8 * n,)))
        elif mode == UNSHUFFLE8:
            unshuffle8_into(carray(source, (8 * n,)), carray(target64, (n,)))

    return numba.cfunc(signature, nopython=True)(entry)
