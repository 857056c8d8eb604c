"""HDF5 files of ``tetherdrag batch``: reading state files chunk by chunk, writing result files.

The layouts are the contract documented in ``docs/hdf5-format.md``. This module only moves
arrays between files and memory and checks them; it computes no physics.

- :class:`StateReader` opens a state file, checks its structure at once (groups, datasets,
  shapes, dtypes), and reads it in row ranges, checking every row (finite values, diameter > 0,
  non-zero length). The first bad row is reported by its index as an
  :class:`~tetherdrag_cli.errors.InputError` naming the file, the dataset and the row.
- :class:`AtomicWriter` writes a new file under a temporary name in the target's directory and
  renames it to the target only when :meth:`AtomicWriter.commit` is called; on any failure or
  interruption the temporary file is removed, so nothing half-written ever appears under the
  requested name. Datasets compressed with ``gzip`` (shuffle + deflate) or stored raw are
  written chunk by chunk with ``write_direct_chunk``: each chunk is shuffled and deflated (by
  ISA-L, the ``isal`` package, or by zlib without it) in a pool of threads, stored in order by
  one more thread, and the file is the same standard HDF5 file h5py's own filter would write, readable by any HDF5 library.
- A full disk (or a file-size limit) while writing is a :class:`NoSpaceError`, one line naming
  the file, with the temporary file removed.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import sys
import threading
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..physics.segment import SegmentStates
from ..system.compiled import KernelSpec, pointer
from ..system.compiled import load as load_kernel
from ..system.files import is_no_space, publish, temporary_beside
from ..system.files import same_file as same_file  # studies/batch.py imports it from here

#: The group of a state file and its datasets of shape (M, 3), in the order they are checked.
STATE_GROUP = "states"
VECTOR_DATASETS = ("q_upper", "q_lower", "dq_upper", "dq_lower")
#: The optional dataset of shape (M,).
DIAMETER_DATASET = "diameter"
STATE_UNITS = {"q_upper": "m", "q_lower": "m", "dq_upper": "m/s", "dq_lower": "m/s", "diameter": "m"}
STATE_DESCRIPTIONS = {
    "q_upper": "position of the upper node, earth frame (x along the wind, z up)",
    "q_lower": "position of the lower node, earth frame",
    "dq_upper": "velocity of the upper node, earth frame",
    "dq_lower": "velocity of the lower node, earth frame",
    "diameter": "tether diameter",
}
#: Compression of written datasets: name -> h5py keyword arguments. ``gzip`` (deflate) is read
#: by every HDF5 library; ``lzf`` needs h5py, PyTables or the LZF filter plugin. ``gzip`` and
#: ``none`` are written as direct chunks (:data:`DIRECT_CODECS`), ``lzf`` through h5py's filter.
COMPRESSION: dict[str, dict[str, Any]] = {
    "gzip": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
    "lzf": {"compression": "lzf", "shuffle": True},
    "none": {},
}
DEFAULT_COMPRESSION = "gzip"
#: Compressions written as direct chunks, by whether they shuffle and deflate.
DIRECT_CODECS = {"gzip": True, "none": False}
#: The deflate level recorded in the file's filter (any reader inflates any level) and ISA-L's
#: level used to deflate (0 to 3; 2 measured fastest on batch results, about 2 % larger than
#: zlib's level 1).
DEFLATE_LEVEL = 1
ISAL_LEVEL = 2
#: Chunks being encoded or waiting to be stored, per compression thread (bounds the memory:
#: two chunks of a batch run's results, 24 HDF5 chunks each, with two threads). When there are
#: more, the caller waits until half are stored, so that it reads on while the threads encode
#: (waiting until nearly all were stored cost 5 to 10 % of a run: medians of 10 runs each).
PENDING_PER_THREAD = 24
#: Rows per HDF5 chunk of written datasets (768 KiB for (rows, 3) float64); fewer when the
#: file has fewer rows.
CHUNK_ROWS = 32768
#: Chunk cache per dataset [bytes] of written files: one chunk is enough for sequential
#: writes. Set explicitly because the library's default differs between HDF5 versions
#: (1 MiB in 1.x, 8 MiB in 2.0), and the cache of every dataset counts towards peak memory.
WRITE_CACHE_BYTES = 1 << 20
#: Chunk cache per dataset [bytes] of state files being read (their chunking is the user's).
READ_CACHE_BYTES = 4 << 20


class NoSpaceError(InputError):
    """The disk (or the process's file-size limit) filled up while writing ``path``."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(str(path), "", "no space left on the device")
        self.args = (f"no space left writing {path}",)


#: HDF5 files whose writes failed for lack of space, kept referenced for the life of the process:
#: closing them (or letting them be collected, which closes them) makes HDF5 flush again, which
#: fails again and has been seen to crash the process (SIGBUS, SIGSEGV). Their temporary file is
#: removed; a command that reports the error ends the process without HDF5's exit handlers.
ABANDONED_FILES: list[Any] = []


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


def _inflate() -> Callable[[bytes, int], bytes]:
    try:
        from isal import isal_zlib
    except ImportError:  # pragma: no cover - isal is a dependency
        import zlib

        return lambda data, size: zlib.decompress(data, bufsize=size)
    return lambda data, size: isal_zlib.decompress(data, bufsize=size)


_INFLATE = _inflate()
#: HDF5's filter identifiers of the filters read directly.
FILTER_DEFLATE = 1
FILTER_SHUFFLE = 2


class CorruptChunkError(Exception):
    """A chunk that does not decode (bad deflate stream or wrong size)."""


class _DirectRows:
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

    @staticmethod
    def open(dataset: Any) -> _DirectRows | None:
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
        return _DirectRows(dataset, int(dataset.chunks[0]), FILTER_SHUFFLE in filters, bool(filters))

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
            raw = _INFLATE(data, size) if self.deflate else data
        except Exception as exc:
            raise CorruptChunkError(f"chunk {index} does not inflate ({exc})") from None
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
            self.dataset.read_direct(out, np.s_[start:stop])
            return _done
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


def _done() -> None:
    return None


def _name(dataset: str) -> str:
    return f"/{STATE_GROUP}/{dataset}"


def _vector_text(row: NDArray[Any]) -> str:
    return "[" + ", ".join(f"{float(v):.17g}" for v in np.ravel(row)) + "]"


@dataclass(frozen=True)
class StateChunk:
    """Rows ``start`` to ``start + len(states)`` of a state file, checked."""

    start: int
    states: SegmentStates


class StateReader:
    """A state file opened for reading in row ranges; use as a context manager.

    Parameters
    ----------
    path : str or Path
        The HDF5 file with ``/states/{q_upper,q_lower,dq_upper,dq_lower}`` (M, 3) float64 [m,
        m/s] and optionally ``/states/diameter`` (M,) float64 [m].
    default_diameter : float, optional
        Diameter [m] of every state when the file has no ``/states/diameter``.

    Raises
    ------
    InputError
        If the file is missing or not HDF5, or a group or dataset is missing, unknown, of the
        wrong dtype or shape; and, from :meth:`read`, at the first bad row.
    """

    def __init__(self, path: str | Path, default_diameter: float | None = None) -> None:
        import h5py

        self.path = str(path)
        p = Path(path)
        if not p.exists():
            if p.is_symlink():
                raise InputError(self.path, "", f"a dangling symbolic link (to {os.readlink(p)!r})")
            raise InputError(self.path, "", "file not found")
        if p.is_dir():
            raise InputError(self.path, "", "is a directory, not an HDF5 state file")
        if not h5py.is_hdf5(self.path):
            raise InputError(self.path, "", "not an HDF5 file")
        try:
            self._file = h5py.File(self.path, "r", rdcc_nbytes=READ_CACHE_BYTES)
        except OSError as exc:
            raise InputError(self.path, "", f"cannot open ({exc})") from None
        try:
            self._datasets, self.has_diameter = self._check_structure(h5py)
        except BaseException:
            self._file.close()
            raise
        if not self.has_diameter and default_diameter is None:
            self._file.close()
            raise InputError(
                self.path,
                _name(DIAMETER_DATASET),
                "missing, and the template has no [segment] diameter to use instead",
            )
        self.default_diameter = default_diameter
        self.n_states = int(self._datasets[VECTOR_DATASETS[0]].shape[0])
        self._direct = {name: _DirectRows.open(ds) for name, ds in self._datasets.items()}
        self._locate_chunks()
        self._pool: ThreadPoolExecutor | None = None
        if any(self._direct.values()):
            self._pool = ThreadPoolExecutor(compression_threads(), thread_name_prefix="tetherdrag-inflate")

    def _locate_chunks(self) -> None:
        """Let the datasets read directly read their chunks' bytes in the pool's threads
        (``os.pread`` on HDF5's descriptor of the file), where the file allows it."""
        try:
            if self._file.driver != "sec2" or self._file.userblock_size != 0:
                return
            fd = int(self._file.id.get_vfd_handle())
        except Exception:  # pragma: no cover - no descriptor to share: HDF5 reads the chunks
            return
        for direct in self._direct.values():
            if direct is not None:
                direct.locate(fd)

    def _check_structure(self, h5py: Any) -> tuple[dict[str, Any], bool]:
        group = self._file.get(STATE_GROUP)
        if group is None:
            raise InputError(self.path, f"/{STATE_GROUP}", "missing (a required group)")
        if not isinstance(group, h5py.Group):
            raise InputError(self.path, f"/{STATE_GROUP}", "must be a group, got a dataset")
        known = (*VECTOR_DATASETS, DIAMETER_DATASET)
        for name in sorted(group):
            if name not in known:
                raise InputError(self.path, _name(name), f"unknown dataset (expected {', '.join(known)})")
        datasets: dict[str, Any] = {}
        rows: int | None = None
        for name in known:
            if name not in group:
                if name == DIAMETER_DATASET:
                    continue
                raise InputError(self.path, _name(name), "missing (a required dataset)")
            try:
                ds = group[name]
            except (KeyError, OSError):  # a soft or external link to nothing
                link = group.get(name, getlink=True)
                target = str(getattr(link, "path", "?"))
                if getattr(link, "filename", None):
                    target = f"{link.filename}:{target}"
                raise InputError(self.path, _name(name), f"a dangling link (to {target!r})") from None
            if not isinstance(ds, h5py.Dataset):
                raise InputError(self.path, _name(name), "must be a dataset, got a group")
            if ds.dtype.kind != "f" or ds.dtype.itemsize != 8:
                raise InputError(self.path, _name(name), f"must be float64, got {ds.dtype}")
            shape = tuple(ds.shape) if ds.shape is not None else ()  # None: an empty dataspace
            expected = "(M,)" if name == DIAMETER_DATASET else "(M, 3)"
            ok = len(shape) == 1 if name == DIAMETER_DATASET else len(shape) == 2 and shape[1] == 3
            if not ok:
                raise InputError(self.path, _name(name), f"must have shape {expected}, got {shape}")
            if rows is None:
                rows = shape[0]
                if rows == 0:
                    raise InputError(self.path, _name(name), "has no rows")
            elif shape[0] != rows:
                raise InputError(
                    self.path, _name(name), f"has {shape[0]} rows, {_name(VECTOR_DATASETS[0])} has {rows}"
                )
            datasets[name] = ds
        return datasets, DIAMETER_DATASET in datasets

    def __enter__(self) -> StateReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        if getattr(self, "_pool", None) is not None:
            assert self._pool is not None
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._file.close()

    def _rows_into(self, name: str, start: int, stop: int, out: NDArray[np.float64]) -> Callable[[], None]:
        """Begin reading rows ``start:stop`` of a dataset into ``out``; the function returned
        waits until they are there. Errors (from either) name the dataset and the rows."""
        direct = self._direct.get(name)
        where = f"{_name(name)} rows {start} to {stop - 1}"

        def guarded(call: Callable[[], Any]) -> Any:
            try:
                return call()
            except CorruptChunkError as exc:
                raise InputError(self.path, where, f"corrupted: {exc}") from None
            except OSError as exc:  # HDF5 cannot read or inflate a chunk
                message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise InputError(self.path, where, f"cannot be read ({message})") from None

        if direct is None:
            guarded(lambda: self._datasets[name].read_direct(out, np.s_[start:stop]))
            return _done
        finish = guarded(lambda: direct.begin_into(start, stop, out, self._pool))
        return lambda: guarded(finish)

    def read(self, start: int, stop: int) -> StateChunk:
        """Rows ``start:stop``, checked; raises :class:`InputError` at the first bad row."""
        n = stop - start
        # One block for the chunk: the four (n, 3) datasets, then the diameters. Chunks read
        # directly inflate in the pool for every dataset at once, straight into their rows.
        block = np.empty(13 * n, dtype=np.float64)
        vectors = block[: 12 * n].reshape(4, n, 3)
        arrays = {name: vectors[k] for k, name in enumerate(VECTOR_DATASETS)}
        diameter = block[12 * n :]
        targets = dict(arrays)
        if self.has_diameter:
            targets[DIAMETER_DATASET] = diameter
        else:
            assert self.default_diameter is not None
            diameter[:] = float(self.default_diameter)
        waits = [self._rows_into(name, start, stop, out) for name, out in targets.items()]
        for wait in waits:
            wait()
        bad = None if rows_look_good(arrays, diameter) else first_bad_row(arrays, diameter, self.has_diameter)
        if bad is not None:
            dataset, row, message = bad
            raise InputError(self.path, f"{_name(dataset)} row {start + row}", message)
        states = SegmentStates(
            arrays["q_upper"], arrays["q_lower"], arrays["dq_upper"], arrays["dq_lower"], diameter
        )
        return StateChunk(start, states)


def rows_look_good(arrays: Mapping[str, NDArray[np.float64]], diameter: NDArray[np.float64]) -> bool:
    """Whether every row passes the rules of :func:`first_bad_row`, by whole-array reductions
    (fast, no array of booleans); where it returns False, :func:`first_bad_row` finds the row.

    A sum is finite only if every term is (an infinity or a NaN makes every partial sum that
    holds it infinite or NaN), so a finite sum of each dataset stands for "all finite"; a sum
    that overflows with finite terms only sends the chunk to :func:`first_bad_row`, which
    finds nothing. A NaN diameter or squared length makes ``min > 0`` false.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # inf + -inf, an overflowing sum
        for name in VECTOR_DATASETS:
            if not math.isfinite(float(np.add.reduce(arrays[name].reshape(-1)))):
                return False
        if not (float(diameter.min()) > 0.0 and float(diameter.max()) < math.inf):
            return False
        t = arrays["q_upper"] - arrays["q_lower"]
        length_sq = np.einsum("mk,mk->m", t, t)
        return bool(float(length_sq.min()) > 0.0 and float(length_sq.max()) < math.inf)


def first_bad_row(
    arrays: Mapping[str, NDArray[np.float64]], diameter: NDArray[np.float64], check_diameter: bool = True
) -> tuple[str, int, str] | None:
    """The first row (by index, then by dataset) that breaks the state-file rules, or ``None``.

    Rules: every value finite; ``diameter > 0`` [m]; a segment of non-zero length, that is
    ``|q_upper - q_lower|^2`` positive and finite in float64 [m^2].

    Returns
    -------
    (dataset, row, message) or None
        ``row`` counts from the first row of the arrays passed.
    """
    found: list[tuple[int, int, str, str]] = []  # (row, rule order, dataset, message)

    def first(mask: Any) -> int | None:
        hits = np.flatnonzero(mask)
        return int(hits[0]) if hits.size else None

    finite = {name: np.isfinite(arrays[name]).all(axis=1) for name in VECTOR_DATASETS}
    for order, name in enumerate(VECTOR_DATASETS):
        a = arrays[name]
        row = first(~finite[name])
        if row is not None:
            found.append((row, order, name, f"must be finite, got {_vector_text(a[row])}"))
    if check_diameter:
        row = first(~np.isfinite(diameter))
        if row is not None:
            found.append((row, 4, DIAMETER_DATASET, f"must be finite, got {float(diameter[row])}"))
        row = first(np.isfinite(diameter) & ~(diameter > 0.0))
        if row is not None:
            found.append((row, 5, DIAMETER_DATASET, f"must be > 0 (metres), got {float(diameter[row]):g}"))
    t = arrays["q_upper"] - arrays["q_lower"]
    with np.errstate(over="ignore", invalid="ignore"):
        length_sq = np.einsum("mk,mk->m", t, t)
    finite_rows = finite["q_upper"] & finite["q_lower"]
    row = first(finite_rows & (length_sq == 0.0))
    if row is not None:
        message = (
            "zero-length segment: equals /states/q_lower"
            if np.array_equal(arrays["q_upper"][row], arrays["q_lower"][row])
            else "segment too short: |q_upper - q_lower|^2 underflows to 0"
        )
        found.append((row, 6, "q_upper", f"{message} ({_vector_text(arrays['q_upper'][row])})"))
    row = first(finite_rows & ~np.isfinite(length_sq))
    if row is not None:
        found.append((row, 7, "q_upper", "segment too long: |q_upper - q_lower|^2 overflows float64"))
    if not found:
        return None
    row, _, name, message = min(found)
    return name, row, message


@dataclass(frozen=True)
class DatasetSpec:
    """A dataset to create: its path, the shape of one row, dtype, and attributes."""

    path: str
    row_shape: tuple[int, ...]
    dtype: str
    attrs: Mapping[str, Any]


def _chunks(n_rows: int, row_shape: tuple[int, ...]) -> tuple[int, ...]:
    return (max(1, min(n_rows, CHUNK_ROWS)), *row_shape)


class _Staged:
    """Rows of one dataset waiting to fill an HDF5 chunk (direct-chunk writing)."""

    def __init__(self, dataset: Any, chunk_rows: int) -> None:
        self.dataset = dataset
        self.chunk_rows = chunk_rows
        self.n_rows = int(dataset.shape[0])
        self.next_row = 0  # rows received so far
        self.buffer: NDArray[Any] | None = None
        self.filled = 0
        self.plan = PlanePlan()

    def new_buffer(self) -> NDArray[Any]:
        # Zeros beyond the last row: the dataset's fill value, never read inside its extent.
        return np.zeros((self.chunk_rows, *self.dataset.shape[1:]), dtype=self.dataset.dtype)


class AtomicWriter:
    """A new HDF5 file written under a temporary name and renamed to ``path`` on commit.

    Parameters
    ----------
    path : str or Path
        The file to create (replaced, on commit, if it exists).
    n_rows : int
        Rows ``M`` of every dataset.
    datasets : sequence of DatasetSpec
        The datasets, created at once, chunked along rows and compressed.
    attrs : mapping
        Attributes of the file's root group.
    groups : mapping of str to mapping
        Attributes of groups (created if the datasets did not create them).
    compression : str
        A key of :data:`COMPRESSION`.
    threads : int, optional
        Threads compressing chunks (default :func:`compression_threads`).

    Use as a context manager: leaving the block without :meth:`commit` (an exception, a
    KeyboardInterrupt, a SystemExit) closes and deletes the temporary file.

    With ``gzip`` and ``none``, rows must be written in order (each dataset from row 0 up); a
    chunk is encoded as soon as its rows are there and stored in order by the calling thread
    (h5py is not called from the pool).

    Raises
    ------
    InputError
        If the directory of ``path`` does not exist or cannot be written.
    NoSpaceError
        If the disk fills up (then the temporary file is removed).
    """

    def __init__(
        self,
        path: str | Path,
        n_rows: int,
        datasets: list[DatasetSpec],
        attrs: Mapping[str, Any],
        groups: Mapping[str, Mapping[str, Any]] | None = None,
        compression: str = DEFAULT_COMPRESSION,
        threads: int | None = None,
    ) -> None:
        import h5py

        self.path = Path(path)
        directory = self.path.parent
        if not directory.is_dir():
            raise InputError(
                str(path), "", f"cannot write: directory {str(directory) or '.'!r} does not exist"
            )
        if self.path.is_dir():
            raise InputError(str(path), "", "cannot write: is a directory")
        self._committed = False
        self._file: Any = None
        self._pool: ThreadPoolExecutor | None = None
        self._storer: ThreadPoolExecutor | None = None
        # per chunk: its encoding, and storing it (in order, by the one storing thread)
        self._pending: deque[tuple[Future[bytes], Future[None]]] = deque()
        self._staged: dict[str, _Staged] = {}
        self._broken = False
        self._direct = compression in DIRECT_CODECS
        self._shuffle_deflate = DIRECT_CODECS.get(compression, False)
        self._threads = threads or compression_threads()
        # A hidden name beside the target (same file system, so the rename is atomic), created
        # exclusively by mkstemp (a planted link is never followed), then opened by h5py; it is
        # given the output mode (0o666 & ~umask) when it is renamed (system/files.publish).
        try:
            fd, tmp = temporary_beside(self.path)
        except OSError as exc:
            raise InputError(str(path), "", f"cannot write ({exc})") from None
        os.close(fd)
        self.temporary = Path(tmp)
        try:
            self._file = h5py.File(tmp, "w", rdcc_nbytes=WRITE_CACHE_BYTES)
        except OSError as exc:
            self.temporary.unlink(missing_ok=True)
            raise InputError(str(path), "", f"cannot write ({exc})") from None
        try:
            with self._space_errors():
                for key, value in attrs.items():
                    self._file.attrs[key] = value
                options = COMPRESSION[compression]
                if compression == "gzip":
                    options = {**options, "compression_opts": DEFLATE_LEVEL}
                self._datasets: dict[str, Any] = {}
                for spec in datasets:
                    chunks = _chunks(n_rows, spec.row_shape)
                    ds = self._file.create_dataset(
                        spec.path,
                        shape=(n_rows, *spec.row_shape),
                        dtype=spec.dtype,
                        chunks=chunks,
                        **options,
                    )
                    for key, value in spec.attrs.items():
                        ds.attrs[key] = value
                    self._datasets[spec.path.strip("/")] = ds
                    if self._direct:
                        self._staged[spec.path.strip("/")] = _Staged(ds, chunks[0])
                for name, group_attrs in (groups or {}).items():
                    group = self._file.require_group(name)
                    for key, value in group_attrs.items():
                        group.attrs[key] = value
            if self._direct:
                self._pool = ThreadPoolExecutor(self._threads, thread_name_prefix="tetherdrag-deflate")
                self._storer = ThreadPoolExecutor(1, thread_name_prefix="tetherdrag-store")
        except BaseException:
            self._discard()
            raise

    def __enter__(self) -> AtomicWriter:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        if not self._committed:
            self._discard()

    def _space_errors(self) -> Any:
        """A context that turns a full disk into :class:`NoSpaceError` naming the target."""
        writer = self

        class _Guard:
            def __enter__(self) -> None:
                return None

            def __exit__(self, kind: Any, value: Any, tb: Any) -> None:
                if value is not None and is_no_space(value):
                    writer._broken = True
                    raise NoSpaceError(writer.path) from None

        return _Guard()

    def write(self, start: int, arrays: Mapping[str, NDArray[Any]]) -> None:
        """Write ``arrays`` (dataset path -> rows) at rows ``start:start + len(rows)``."""
        with self._space_errors():
            if not self._direct:
                for name, rows in arrays.items():
                    self._datasets[name.strip("/")][start : start + len(rows)] = rows
                return
            for name, rows in arrays.items():
                self._stage(self._staged[name.strip("/")], start, rows)
            self._store(len(self._pending) > PENDING_PER_THREAD * self._threads)

    def _stage(self, staged: _Staged, start: int, rows: NDArray[Any]) -> None:
        if start != staged.next_row:
            raise ValueError(
                f"{staged.dataset.name}: rows must be written in order (got row {start}, "
                f"expected {staged.next_row})"
            )
        n = len(rows)
        if staged.next_row + n > staged.n_rows:
            raise ValueError(f"{staged.dataset.name}: rows beyond {staged.n_rows}")
        size = staged.chunk_rows
        position = 0
        while position < n:
            row = staged.next_row + position  # row of the file that rows[position] is
            if staged.filled == 0 and n - position >= size:
                self._submit(staged, row, rows[position : position + size])
                position += size
                continue
            if staged.buffer is None:
                staged.buffer = staged.new_buffer()
            take = min(size - staged.filled, n - position)
            staged.buffer[staged.filled : staged.filled + take] = rows[position : position + take]
            staged.filled += take
            position += take
            if staged.filled == size or row + take == staged.n_rows:
                self._submit(staged, row + take - staged.filled, staged.buffer)
                staged.buffer, staged.filled = None, 0
        staged.next_row += n

    def _submit(self, staged: _Staged, row: int, block: NDArray[Any]) -> None:
        assert self._pool is not None and self._storer is not None
        if len(block) < staged.chunk_rows:  # the file's last chunk, from the caller's rows
            padded = staged.new_buffer()
            padded[: len(block)] = block
            block = padded
        offset = (row, *([0] * (staged.dataset.ndim - 1)))
        encoded = self._pool.submit(encode_chunk, block, self._shuffle_deflate, staged.plan)
        stored = self._storer.submit(_store_chunk, staged.dataset, offset, encoded)
        self._pending.append((encoded, stored))

    def _store(self, wait: bool) -> None:
        """Raise the error of any chunk stored so far; with ``wait``, wait until few are left."""
        left = PENDING_PER_THREAD * self._threads // 2
        while self._pending:
            stored = self._pending[0][1]
            if not stored.done() and not (wait and len(self._pending) > left):
                return
            stored.result()
            self._pending.popleft()

    def set_attrs(self, attrs: Mapping[str, Any]) -> None:
        """Set (or overwrite) attributes of the root group."""
        with self._space_errors():
            for key, value in attrs.items():
                self._file.attrs[key] = value

    def commit(self) -> None:
        """Store the last chunks, close the file and rename it to the requested path."""
        with self._space_errors():
            for staged in self._staged.values():
                if staged.next_row != staged.n_rows:
                    raise ValueError(
                        f"{staged.dataset.name}: {staged.next_row} of {staged.n_rows} rows written"
                    )
            while self._pending:
                self._pending[0][1].result()
                self._pending.popleft()
            self._shutdown_pool()
            self._file.close()
            publish(self.temporary, self.path)
        self._committed = True

    def _shutdown_pool(self) -> None:
        if self._pool is not None:
            for encoded, stored in self._pending:
                stored.cancel()
                encoded.cancel()
            self._pending.clear()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._storer is not None:
            self._storer.shutdown(wait=True, cancel_futures=True)
            self._storer = None

    def _discard(self) -> None:
        try:
            self._shutdown_pool()
            if self._file is not None and self._broken:
                ABANDONED_FILES.append((self._file, self._datasets if hasattr(self, "_datasets") else {}))
            elif self._file is not None:
                try:
                    self._file.close()
                except (OSError, RuntimeError) as exc:  # the file is removed below either way
                    if not is_no_space(exc):
                        raise
                    ABANDONED_FILES.append((self._file, getattr(self, "_datasets", {})))
        finally:
            self.temporary.unlink(missing_ok=True)


def _store_chunk(dataset: Any, offset: tuple[int, ...], encoded: Future[bytes]) -> None:
    """Write one encoded chunk where it belongs (in the storing thread, chunk after chunk)."""
    dataset.id.write_direct_chunk(offset, encoded.result(), filter_mask=0)


def state_specs(with_diameter: bool = True) -> list[DatasetSpec]:
    """The datasets of a state file (for writing one, e.g. ``tetherdrag batch --example``)."""
    specs = [
        DatasetSpec(_name(n), (3,), "f8", {"unit": STATE_UNITS[n], "description": STATE_DESCRIPTIONS[n]})
        for n in VECTOR_DATASETS
    ]
    if with_diameter:
        specs.append(
            DatasetSpec(
                _name(DIAMETER_DATASET),
                (),
                "f8",
                {"unit": STATE_UNITS[DIAMETER_DATASET], "description": STATE_DESCRIPTIONS[DIAMETER_DATASET]},
            )
        )
    return specs


def state_arrays(states: SegmentStates) -> dict[str, NDArray[np.float64]]:
    """The dataset paths of a state file mapped to the arrays of ``states``."""
    return {
        _name("q_upper"): states.upper_position,
        _name("q_lower"): states.lower_position,
        _name("dq_upper"): states.upper_velocity,
        _name("dq_lower"): states.lower_velocity,
        _name(DIAMETER_DATASET): states.diameter,
    }
