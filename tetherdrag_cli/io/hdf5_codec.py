"""HDF5 chunks as stored: the shuffle and deflate filters done here instead of by HDF5.

:mod:`.hdf5io` reads and writes state and result files; this module turns a chunk of rows
into the bytes HDF5's shuffle and deflate filters would store, and back, faster than HDF5's
filter pipeline and in threads (the layouts are those of ``docs/hdf5-format.md``):

- :func:`encode_chunk`: shuffled (:func:`shuffle_bytes`, compiled by numba through
  :mod:`tetherdrag_cli.system.compiled`, or numpy's transpose) and deflated by ISA-L (the
  ``isal`` package, zlib without it) in one zlib stream, its byte planes deflated or stored
  as a :class:`PlanePlan` decides (:func:`deflate_planes_with`).
- :class:`DirectRows`: rows of a chunked dataset read chunk by chunk with
  ``read_direct_chunk`` (or ``os.pread`` where the chunks are located), inflated and
  unshuffled in threads, straight into the caller's array.
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..system.compiled import KernelSpec, pointer
from ..system.compiled import load as load_kernel

#: The deflate level recorded in the file's filter (any reader inflates any level) and ISA-L's
#: level used to deflate (0 to 3; 2 measured fastest on batch results, about 2 % larger than
#: zlib's level 1).
DEFLATE_LEVEL = 1
ISAL_LEVEL = 2


def compression_threads() -> int:
    """Threads that compress chunks: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _deflate() -> Callable[[Any, int], bytes]:
    try:
        from isal import isal_zlib
    except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same format
        import zlib

        return lambda data, _level: zlib.compress(data, DEFLATE_LEVEL)
    return lambda data, level: isal_zlib.compress(data, level)


_COMPILED_SHUFFLE: dict[str, Any] = {}
_P = ctypes.c_void_p
_I = ctypes.c_int64
#: The byte shuffle of :mod:`.shuffle_kernel` as a native kernel (``build_entry``).
SHUFFLE_KERNEL = KernelSpec(
    "byte-shuffle", f"{__package__}.shuffle_kernel", "build_entry", (_I, _I, _I, _P, _P, _P, _P)
)


class _CompiledShuffle:
    """The functions of :mod:`.shuffle_kernel` on numpy arrays, through its C entry."""

    def __init__(self, function: Callable[..., None]) -> None:
        self.function = function

    def _call(self, mode: int, n: int, itemsize: int, source: NDArray[Any], target: NDArray[Any]) -> None:
        if source.nbytes != n * itemsize or target.nbytes != n * itemsize:
            raise ValueError("byte shuffle: the arrays hold different numbers of bytes")
        src, dst = pointer(source), pointer(target)
        self.function(mode, n, itemsize, src, dst, src, dst)

    def shuffle_into(self, source: NDArray[np.uint8], target: NDArray[np.uint8], itemsize: int) -> None:
        self._call(0, source.size // itemsize, itemsize, source, target)

    def unshuffle_into(self, source: NDArray[np.uint8], target: NDArray[np.uint8], itemsize: int) -> None:
        self._call(1, source.size // itemsize, itemsize, source, target)

    def shuffle8_into(self, source: NDArray[np.uint64], target: NDArray[np.uint8]) -> None:
        self._call(2, source.size, 8, source, target)

    def unshuffle8_into(self, source: NDArray[np.uint8], target: NDArray[np.uint64]) -> None:
        self._call(3, target.size, 8, source, target)


def use_compiled_shuffle() -> bool:
    """Load the compiled byte shuffle (:mod:`.shuffle_kernel`, by
    :func:`~tetherdrag_cli.system.compiled.load`: numba is not imported once it is cached) if
    numba is allowed and installed; afterwards :func:`shuffle_bytes` uses it. Returns whether
    it is in use."""
    if "module" not in _COMPILED_SHUFFLE:
        module: Any = None
        if os.environ.get("TETHERDRAG_NO_NUMBA", "") in ("", "0"):
            try:
                module = _CompiledShuffle(load_kernel(SHUFFLE_KERNEL).function)
            except ImportError:  # pragma: no cover - numba is a dependency
                module = None
        _COMPILED_SHUFFLE["module"] = module
    return _COMPILED_SHUFFLE["module"] is not None


def shuffle_bytes(block: NDArray[Any], out: NDArray[np.uint8] | None = None) -> NDArray[np.uint8]:
    """HDF5's shuffle filter: byte ``k`` of every element, then byte ``k + 1``, ... (a copy,
    into ``out`` if given: a flat uint8 array of the block's size)."""
    raw = np.ascontiguousarray(block).view(np.uint8).reshape(-1)
    itemsize = block.dtype.itemsize
    module = _COMPILED_SHUFFLE.get("module")
    if module is not None:
        if out is None:
            out = np.empty_like(raw)
        elif out.shape != raw.shape or out.dtype != np.uint8:
            raise ValueError(f"shuffle: out has shape {out.shape}, not {raw.shape} bytes")
        if itemsize == 8 and sys.byteorder == "little":
            module.shuffle8_into(raw.view(np.uint64), out)
        else:
            module.shuffle_into(raw, out, itemsize)
        return out
    return np.ascontiguousarray(raw.reshape(-1, itemsize).T).reshape(-1)


def unshuffle_bytes(data: bytes | NDArray[Any], dtype: np.dtype[Any]) -> NDArray[Any]:
    """The inverse of :func:`shuffle_bytes`: a flat array of ``dtype``."""
    raw = np.frombuffer(data, dtype=np.uint8)
    module = _COMPILED_SHUFFLE.get("module")
    if module is not None:
        if dtype.itemsize == 8 and sys.byteorder == "little" and raw.size % 8 == 0:
            words = np.empty(raw.size // 8, dtype=np.uint64)
            module.unshuffle8_into(raw, words)
            return words.view(dtype)
        out = np.empty_like(raw)
        module.unshuffle_into(raw, out, dtype.itemsize)
        return out.view(dtype)
    return np.ascontiguousarray(raw.reshape(dtype.itemsize, -1).T).view(dtype).ravel()


class PlanePlan:
    """Which byte planes of a dataset's chunks are deflated (True) or stored, decided from one
    chunk's samples and used for the next :data:`PLAN_CHUNKS` chunks of the dataset (the
    values of one dataset compress alike; a sample costs about 20 us of ISA-L's set-up, as
    much as deflating a whole exponent plane). Shared by the threads encoding the dataset; a
    race only means one more sampling."""

    def __init__(self) -> None:
        self.planes: tuple[bool, ...] | None = None
        self.uses = 0


#: Chunks encoded with one :class:`PlanePlan` before its planes are sampled again.
PLAN_CHUNKS = 16


def encode_chunk(block: NDArray[Any], shuffle_deflate: bool, plan: PlanePlan | None = None) -> bytes:
    """A full HDF5 chunk as stored: shuffled and deflated (zlib format), or raw bytes; with a
    ``plan``, the planes to deflate are those it holds (sampled anew when it has none or is
    used up)."""
    if not shuffle_deflate:
        return np.ascontiguousarray(block).tobytes()
    itemsize = block.dtype.itemsize
    data = (
        shuffle_bytes(block, _scratch(block.nbytes))
        if itemsize > 1
        else np.ascontiguousarray(block).view(np.uint8)
    )
    if _RAW_DEFLATE is None or itemsize == 1 or data.size < PLANES_FROM:
        return _DEFLATE(data, ISAL_LEVEL)  # one plane, or small: the planes' framing would show
    planes = None
    if plan is not None and plan.planes is not None and plan.uses < PLAN_CHUNKS:
        planes = plan.planes
        plan.uses += 1
    stream, chosen = deflate_planes_with(data, itemsize, planes)
    if plan is not None and planes is None:
        plan.planes, plan.uses = chosen, 1
    return stream


_DEFLATE = _deflate()
_SCRATCH = threading.local()


def _scratch(nbytes: int) -> NDArray[np.uint8]:
    """This thread's buffer for a shuffled chunk (reused: fresh memory costs page faults, about
    a quarter of the shuffle's time; the deflated bytes are copies, so it is free again after)."""
    buffer = getattr(_SCRATCH, "buffer", None)
    if buffer is None or buffer.size < nbytes:
        buffer = np.empty(nbytes, dtype=np.uint8)
        _SCRATCH.buffer = buffer
    return buffer[:nbytes]


def _raw_deflate() -> Callable[[Any], bytes] | None:
    try:
        from isal import isal_zlib
    except ImportError:  # pragma: no cover - isal is a dependency
        return None

    def compress(data: Any) -> bytes:
        engine = isal_zlib.compressobj(ISAL_LEVEL, isal_zlib.DEFLATED, -15)
        return bytes(engine.compress(data)) + bytes(engine.flush(isal_zlib.Z_SYNC_FLUSH))

    return compress


_RAW_DEFLATE = _raw_deflate()
#: The zlib header of a deflate stream with a 32 KiB window (RFC 1950; ``0x7801 % 31 == 0``).
ZLIB_HEADER = b"\x78\x01"
#: The last block of every stream: an empty stored block with the final bit (RFC 1951, 3.2.4).
FINAL_BLOCK = b"\x01\x00\x00\xff\xff"
#: Longest stored block (RFC 1951: LEN is 16 bits).
STORED_MAX = 65535
#: Bytes of a plane compressed to decide whether the plane is compressed or stored.
PLANE_SAMPLE = 4096
#: A plane is compressed when its sample compresses below this fraction of its size.
PLANE_COMPRESSED_BELOW = 0.9
#: Chunks of fewer bytes are deflated whole (the framing of the planes costs about 5 bytes each).
PLANES_FROM = 16384


def _stored_blocks(plane: memoryview) -> list[bytes | memoryview]:
    """``plane`` as non-final stored deflate blocks (the stream is byte-aligned before each)."""
    parts: list[bytes | memoryview] = []
    for start in range(0, len(plane), STORED_MAX):
        piece = plane[start : start + STORED_MAX]
        size = len(piece)
        parts.append(bytes((0, size & 0xFF, size >> 8, ~size & 0xFF, (~size >> 8) & 0xFF)))
        parts.append(piece)
    return parts


def deflate_planes(data: NDArray[np.uint8], planes: int) -> bytes:
    """``data`` (shuffled bytes: ``planes`` equal planes, one per byte of an element) as one
    standard zlib stream, each plane deflated (ISA-L, :data:`ISAL_LEVEL`) or stored.

    After the byte shuffle, the low bytes of the mantissas of computed doubles are random and
    do not compress; deflating them is most of the time a general-purpose encoder spends, for
    nothing. Here a plane whose first :data:`PLANE_SAMPLE` bytes do not deflate below
    :data:`PLANE_COMPRESSED_BELOW` of their size is written as stored blocks (RFC 1951, 3.2.4:
    a copy), every other plane is deflated; each part ends on a byte (a sync flush), the stream
    ends with an empty final block and the Adler-32 of all the bytes (RFC 1950). Any inflater
    reads it: HDF5's deflate filter, zlib, h5py, h5dump.
    """
    return deflate_planes_with(data, planes)[0]


def deflate_planes_with(
    data: NDArray[np.uint8], planes: int, chosen: tuple[bool, ...] | None = None
) -> tuple[bytes, tuple[bool, ...]]:
    """:func:`deflate_planes`, with the planes to deflate given (``chosen``, one flag per
    plane) or sampled (None); returns the stream and the flags used."""
    assert _RAW_DEFLATE is not None
    flat = memoryview(np.ascontiguousarray(data).reshape(-1).data).cast("B")
    size = len(flat) // planes if planes > 0 and len(flat) % planes == 0 else len(flat)
    parts: list[bytes | memoryview] = [ZLIB_HEADER]
    flags: list[bool] = []
    for index, start in enumerate(range(0, len(flat), max(size, 1))):
        plane = flat[start : start + size]
        if chosen is not None and index < len(chosen):
            deflate = chosen[index]
        else:
            sample = plane[:PLANE_SAMPLE]
            deflate = len(_RAW_DEFLATE(sample)) < PLANE_COMPRESSED_BELOW * len(sample)
        flags.append(deflate)
        if deflate:
            parts.append(_RAW_DEFLATE(plane))
        else:
            parts.extend(_stored_blocks(plane))
    parts.append(FINAL_BLOCK)
    parts.append(_adler32(flat).to_bytes(4, "big"))
    return b"".join(parts), tuple(flags)


def _adler32(data: Any) -> int:
    try:
        from isal import isal_zlib
    except ImportError:  # pragma: no cover - isal is a dependency
        import zlib

        return zlib.adler32(data)
    return int(isal_zlib.adler32(data))


def _inflater() -> Callable[[], Any]:
    """A new inflating engine (ISA-L's, zlib's without it), ``decompress(data, max_length)``."""
    try:
        from isal import isal_zlib
    except ImportError:  # pragma: no cover - isal is a dependency
        import zlib

        return zlib.decompressobj
    return isal_zlib.decompressobj


def _inflate_at_most(data: bytes, size: int) -> bytes:
    """``data`` inflated, at most ``size + 1`` bytes of it: a stream that inflates to more is
    found by its length, without inflating the rest (a deflate bomb stays a few bytes)."""
    return bytes(_INFLATER().decompress(data, size + 1))


#: Bytes inflated at a time by :func:`inflated_size_within`.
INFLATE_PIECE = 1 << 20


def inflated_size_within(data: bytes, limit: int) -> bool:
    """Whether the deflate (zlib) stream at the start of ``data`` inflates to at most ``limit``
    bytes, inflated :data:`INFLATE_PIECE` bytes at a time and nothing kept. A stream that does
    not inflate passes: the reader that inflates it reports it."""
    engine = _INFLATER()
    total = 0
    pending = data
    try:
        while pending:
            total += len(engine.decompress(pending, INFLATE_PIECE))
            if total > limit:
                return False
            if engine.eof:
                break
            pending = engine.unconsumed_tail
    except MemoryError:
        raise
    except Exception:  # not a deflate stream: HDF5's filter reports it
        return True
    return True


_INFLATER = _inflater()
#: HDF5's filter identifiers of the filters read directly.
FILTER_DEFLATE = 1
FILTER_SHUFFLE = 2


class CorruptChunkError(Exception):
    """A chunk that does not decode (bad deflate stream or wrong size)."""


class DirectRows:
    """Rows of a chunked dataset read chunk by chunk, inflated without HDF5's filter pipeline.

    Used where the dataset is chunked by whole rows and its filters are deflate, shuffle then
    deflate, or none: then ``read_direct_chunk`` and ISA-L's inflate (in threads) give the
    same bytes as h5py's filters, about three times faster. ``None`` from :meth:`open` means
    "read it through h5py".
    """

    def __init__(self, dataset: Any, chunk_rows: int, shuffle: bool, deflate: bool) -> None:
        self.dataset = dataset
        self.chunk_rows = chunk_rows
        self.shuffle = shuffle
        self.deflate = deflate
        self.n_rows = int(dataset.shape[0])
        self.row_shape = tuple(dataset.shape[1:])
        self.dtype = dataset.dtype
        self._cached: tuple[int, NDArray[Any]] | None = None
        # Where each stored chunk is in the file (chunk index -> byte offset, size), when its
        # bytes may be read with os.pread in any thread (:meth:`locate`); else HDF5 reads them.
        self._fd: int | None = None
        self._where: dict[int, tuple[int, int]] = {}
        #: Called with the rows before HDF5 reads them itself (a chunk with a filter skipped).
        self.before_hdf5_reads: Callable[[int, int], None] | None = None

    @staticmethod
    def open(dataset: Any) -> DirectRows | None:
        import h5py

        try:
            plist = dataset.id.get_create_plist()
            if plist.get_layout() != h5py.h5d.CHUNKED or dataset.chunks is None:
                return None
            if tuple(dataset.chunks[1:]) != tuple(dataset.shape[1:]):
                return None
            filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
        except Exception:  # anything unusual: h5py's own path
            return None
        if filters not in ([], [FILTER_DEFLATE], [FILTER_SHUFFLE, FILTER_DEFLATE]):
            return None
        stored = dataset.id.get_type()
        if not (stored.equal(h5py.h5t.IEEE_F64LE) or stored.equal(h5py.h5t.IEEE_F64BE)):
            return None  # another layout of 8-byte floats: HDF5 converts it
        return DirectRows(dataset, int(dataset.chunks[0]), FILTER_SHUFFLE in filters, bool(filters))

    def locate(self, fd: int) -> bool:
        """Find every stored chunk in the file (one HDF5 call), so that its bytes can be read
        by ``os.pread`` on ``fd``, HDF5's own descriptor of the file, in the pool's threads
        instead of by HDF5 in the calling thread. Only for chunks stored with every filter
        (filter mask 0), and only if the first chunk so read is the bytes HDF5 gives; returns
        whether it is in use. The caller makes sure the file has no user block (addresses
        in it are then offsets in the file) and is opened with the default (sec2) driver."""
        where: dict[int, tuple[int, int]] = {}

        def visit(info: Any) -> None:
            if info.filter_mask == 0 and info.size > 0:
                where[int(info.chunk_offset[0]) // self.chunk_rows] = (int(info.byte_offset), int(info.size))

        try:
            self.dataset.id.chunk_iter(visit)
            if where:
                index = min(where)
                offset, size = where[index]
                if os.pread(fd, size, offset) != self.chunk_bytes(index):
                    return False
        except Exception:  # an older HDF5 without chunk_iter, or anything unusual
            return False
        self._fd, self._where = fd, where
        return True

    def _read_at(self, index: int) -> bytes:
        """The stored bytes of a located chunk, read from the file (any thread)."""
        assert self._fd is not None
        offset, size = self._where[index]
        return os.pread(self._fd, size, offset)

    def chunk_bytes(self, index: int) -> bytes:
        """The stored bytes of chunk ``index`` (the calling thread talks to HDF5)."""
        offset = (index * self.chunk_rows, *([0] * len(self.row_shape)))
        mask, data = self.dataset.id.read_direct_chunk(offset)
        if mask != 0:  # a filter was skipped for this chunk: let HDF5 sort it out
            return b""
        return bytes(data)

    def _inflated(self, index: int, data: bytes) -> bytes:
        """The raw bytes of chunk ``index`` (any thread: no HDF5 call)."""
        count = self.chunk_rows * int(np.prod(self.row_shape, dtype=np.int64))
        size = count * self.dtype.itemsize
        try:
            raw = _inflate_at_most(data, size) if self.deflate else data
        except MemoryError:  # not corrupt: the reader says what ran out
            raise
        except Exception as exc:
            raise CorruptChunkError(f"chunk {index} does not inflate ({exc or type(exc).__name__})") from None
        if len(raw) > size:
            raise CorruptChunkError(
                f"chunk {index} inflates to more than the {size:,} bytes it holds (a deflate bomb?)"
            )
        if len(raw) != size:
            raise CorruptChunkError(f"chunk {index} has {len(raw)} bytes, expected {size}")
        return raw

    def decode(self, index: int, data: bytes) -> NDArray[Any]:
        """Chunk ``index`` as an array of rows (runs in any thread: no HDF5 call)."""
        raw = self._inflated(index, data)
        flat = unshuffle_bytes(raw, self.dtype) if self.shuffle else np.frombuffer(raw, dtype=self.dtype)
        return flat.reshape(self.chunk_rows, *self.row_shape)

    def decode_into(self, index: int, data: bytes | None, target: NDArray[np.float64]) -> None:
        """Chunk ``index``, every row of it, decoded straight into ``target`` (C-contiguous
        float64 rows of this dataset's native-order dtype; any thread): no array of its own.
        ``data`` None: a located chunk, read here."""
        raw = self._inflated(index, self._read_at(index) if data is None else data)
        assert target.flags.c_contiguous  # reshape(-1) must be a view of it, not a copy
        flat = target.reshape(-1)
        if not self.shuffle:
            flat.view(np.uint8)[:] = np.frombuffer(raw, dtype=np.uint8)
            return
        module = _COMPILED_SHUFFLE.get("module")
        if module is not None and sys.byteorder == "little" and hasattr(module, "unshuffle8_into"):
            module.unshuffle8_into(np.frombuffer(raw, dtype=np.uint8), flat.view(np.uint64))
        else:  # numpy's transpose of the byte planes, written in place
            planes = np.frombuffer(raw, dtype=np.uint8).reshape(8, -1)
            flat.view(np.uint8).reshape(-1, 8)[:] = planes.T

    def read(self, start: int, stop: int, pool: ThreadPoolExecutor | None) -> NDArray[np.float64]:
        """Rows ``start:stop`` as float64 (native byte order)."""
        out = np.empty((stop - start, *self.row_shape), dtype=np.float64)
        self.begin_into(start, stop, out, pool)()
        return out

    def begin_into(
        self, start: int, stop: int, out: NDArray[np.float64], pool: ThreadPoolExecutor | None
    ) -> Callable[[], None]:
        """Start reading rows ``start:stop`` into ``out`` (C-contiguous float64, one row each);
        the chunks inflate in ``pool`` meanwhile and the function returned waits for them.

        A chunk whose rows all fall in the range is decoded straight into its rows of ``out``;
        one that the range cuts (or of another byte order) is decoded on its own and its rows
        copied, and the last such chunk is kept for the next read, which starts in it.
        """
        size = self.chunk_rows
        first, last = start // size, (stop - 1) // size
        indices = list(range(first, last + 1))
        cached = self._cached if self._cached is not None and self._cached[0] in indices else None
        todo = [i for i in indices if cached is None or i != cached[0]]
        # Chunks not located (not stored, or stored with a filter skipped) are HDF5's to read.
        stored: dict[int, bytes | None] = {i: None if i in self._where else self.chunk_bytes(i) for i in todo}
        if any(data is not None and len(data) == 0 for data in stored.values()):
            if self.before_hdf5_reads is not None:
                self.before_hdf5_reads(start, stop)
            self.dataset.read_direct(out, np.s_[start:stop])
            return waited
        native = self.dtype == np.dtype(np.float64)
        self._cached = None
        work: list[tuple[int, Future[Any] | None, Any]] = []
        for i in indices:
            lo, hi = max(start, i * size), min(stop, (i + 1) * size)
            rows = out[lo - start : hi - start]
            if cached is not None and i == cached[0]:
                rows[:] = cached[1][lo - i * size : hi - i * size]
                continue
            whole = native and lo == i * size and hi == (i + 1) * size
            if whole:
                call: Callable[[], Any] = functools.partial(self.decode_into, i, stored[i], rows)
            else:
                call = functools.partial(self._decode_rows, i, stored[i], rows, lo - i * size)
            if pool is None:
                work.append((i, None, call()))
            else:
                work.append((i, pool.submit(call), None))
        return functools.partial(self._finish, last, work)

    def _decode_rows(
        self, index: int, data: bytes | None, rows: NDArray[np.float64], offset: int
    ) -> NDArray[Any]:
        """Chunk ``index`` decoded on its own; its rows from ``offset`` copied into ``rows``."""
        block = self.decode(index, self._read_at(index) if data is None else data)
        rows[:] = block[offset : offset + len(rows)]
        return block

    def _finish(self, last: int, work: list[tuple[int, Future[Any] | None, Any]]) -> None:
        for i, future, block in work:
            if future is not None:
                block = future.result()
            if i == last and block is not None:
                self._cached = (i, block)


def waited() -> None:
    """What a read that has nothing left to wait for returns."""
    return None
