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
  ISA-L, the ``isal`` package, or by zlib without it) in a pool of threads
  (:mod:`.hdf5_codec`), stored in order by one more thread, and the file is the same standard
  HDF5 file h5py's own filter would write, readable by any HDF5 library. The temporary file and
  the rename are :mod:`tetherdrag_cli.system.files`' (mode 0644 under the usual umask, fsynced).
- A full disk (or a file-size limit) while writing is a :class:`NoSpaceError`, one line naming
  the file, with the temporary file removed.
"""

from __future__ import annotations

import functools
import math
import os
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, did_you_mean
from ..physics.segment import SegmentStates
from ..system.files import is_no_space, publish, temporary_beside
from .hdf5_checks import InflateGuard, LinkedFiles, memory_limit_text, open_for_reading, shown
from .hdf5_codec import (
    DEFLATE_LEVEL,
    CorruptChunkError,
    DirectRows,
    PlanePlan,
    compression_threads,
    encode_chunk,
    waited,
)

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


def _cannot_create(path: str | Path, exc: OSError) -> InputError:
    """The one line of a result file that could not be created: a full disk (or file-size
    limit) before HDF5 wrote its first bytes is :class:`NoSpaceError`, not HDF5's message of
    several lines."""
    if is_no_space(exc):
        return NoSpaceError(path)
    return InputError(str(path), "", f"cannot write ({exc})")


#: HDF5 files whose writes failed for lack of space, kept referenced for the life of the process:
#: closing them (or letting them be collected, which closes them) makes HDF5 flush again, which
#: fails again and has been seen to crash the process (SIGBUS, SIGSEGV). Their temporary file is
#: removed; a command that reports the error ends the process without HDF5's exit handlers.
ABANDONED_FILES: list[Any] = []


def _name(dataset: str) -> str:
    return f"/{STATE_GROUP}/{dataset}"


def _kind_of(obj: Any, h5py: Any) -> str:
    if isinstance(obj, h5py.Dataset):
        return "a dataset"
    if isinstance(obj, h5py.Group):
        return "a group"
    if isinstance(obj, h5py.Datatype):
        return "a named datatype"
    return "an object of another kind"  # pragma: no cover - h5py knows no other kind


def _check_dataset(path: str, name: str, ds: Any, rows: int | None, h5py: Any) -> int:
    """The checks of one dataset of ``/states``: a float64 dataset of shape (M, 3) (``diameter``:
    (M,)), M >= 1 and that of the datasets before it (``rows``); returns its M."""
    key = _name(name)
    if not isinstance(ds, h5py.Dataset):
        raise InputError(path, key, f"must be a dataset, got {_kind_of(ds, h5py)}")
    try:
        dtype = ds.dtype
    except Exception:  # an HDF5 type with no numpy equivalent
        raise InputError(path, key, "must be float64, got an HDF5 type h5py cannot read") from None
    if dtype.kind != "f" or dtype.itemsize != 8:
        raise InputError(path, key, f"must be float64, got {shown(dtype)}")
    expected = "(M,)" if name == DIAMETER_DATASET else "(M, 3)"
    if ds.shape is None:
        raise InputError(path, key, f"must have shape {expected}, got a null dataspace (no values)")
    shape = tuple(int(n) for n in ds.shape)
    ok = len(shape) == 1 if name == DIAMETER_DATASET else len(shape) == 2 and shape[1] == 3
    if not ok:
        raise InputError(path, key, f"must have shape {expected}, got {shape}")
    if rows is None:
        if shape[0] == 0:
            raise InputError(path, key, "has no rows")
        return shape[0]
    if shape[0] != rows:
        raise InputError(path, key, f"has {shape[0]} rows, {_name(VECTOR_DATASETS[0])} has {rows}")
    return rows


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
        self._file = open_for_reading(self.path, READ_CACHE_BYTES)
        self._linked = LinkedFiles(self.path, self._file, READ_CACHE_BYTES)
        try:
            self._datasets, self.has_diameter = self._check_structure(h5py)
            if not self.has_diameter and default_diameter is None:
                raise InputError(
                    self.path,
                    _name(DIAMETER_DATASET),
                    "missing, and the template has no [segment] diameter to use instead",
                )
        except MemoryError:
            self._close_files()
            raise InputError(
                self.path, "", f"out of memory checking its structure{memory_limit_text()}"
            ) from None
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:  # HDF5 cannot read it
            self._close_files()
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(self.path, "", f"cannot be read ({shown(text, 300)})") from None
        except BaseException:
            self._close_files()
            raise
        self.default_diameter = default_diameter
        self.n_states = int(self._datasets[VECTOR_DATASETS[0]].shape[0])
        self._direct = {name: DirectRows.open(ds) for name, ds in self._datasets.items()}
        self._guards: dict[str, InflateGuard] = {}
        for name, ds in self._datasets.items():
            guard = InflateGuard.open(ds)
            if guard is not None:
                self._guards[name] = guard
                direct = self._direct[name]
                if direct is not None:
                    direct.before_hdf5_reads = functools.partial(self._check_inflation, name)
        self._locate_chunks()
        self._pool: ThreadPoolExecutor | None = None
        if any(self._direct.values()):
            self._pool = ThreadPoolExecutor(compression_threads(), thread_name_prefix="tetherdrag-inflate")

    def _locate_chunks(self) -> None:
        """Let the datasets read directly read their chunks' bytes in the pool's threads
        (``os.pread`` on HDF5's descriptor of each dataset's file), where the file allows it."""
        for direct in self._direct.values():
            if direct is None:
                continue
            try:
                file = direct.dataset.file
                if file.driver != "sec2" or file.userblock_size != 0:
                    continue
                fd = int(file.id.get_vfd_handle())
            except Exception:  # pragma: no cover - no descriptor to share: HDF5 reads the chunks
                continue
            direct.locate(fd)

    def _check_inflation(self, name: str, start: int, stop: int) -> None:
        """Before HDF5 inflates rows ``start:stop`` of a dataset itself: its chunks there
        inflate to no more than they hold (:class:`~.hdf5_checks.InflateGuard`)."""
        where = f"{_name(name)} rows {start} to {stop - 1}"
        self._guards[name].check_rows(start, stop, lambda message: InputError(self.path, where, message))

    def _check_structure(self, h5py: Any) -> tuple[dict[str, Any], bool]:
        key = f"/{STATE_GROUP}"
        if self._file.get(STATE_GROUP, getlink=True) is None:
            raise InputError(self.path, key, "missing (a required group)")
        group, _ = self._linked.resolve(self._file, key, key)
        if not isinstance(group, h5py.Group):
            raise InputError(self.path, key, f"must be a group, got {_kind_of(group, h5py)}")
        known = (*VECTOR_DATASETS, DIAMETER_DATASET)
        for name in group:  # by name, stopping at the first unknown one (a group may hold millions)
            if name not in known:
                hint = did_you_mean(name, known)
                raise InputError(
                    self.path, _name(shown(name)), f"unknown dataset (expected {', '.join(known)}){hint}"
                )
        datasets: dict[str, Any] = {}
        rows: int | None = None
        for name in known:
            if group.get(name, getlink=True) is None:
                if name == DIAMETER_DATASET:
                    continue
                raise InputError(self.path, _name(name), "missing (a required dataset)")
            ds, _ = self._linked.resolve(group, name, _name(name))
            rows = _check_dataset(self.path, name, ds, rows, h5py)
            self._linked.check_stored(ds, _name(name))
            datasets[name] = ds
        return datasets, DIAMETER_DATASET in datasets

    def __enter__(self) -> StateReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file (and the files its links led to)."""
        if getattr(self, "_pool", None) is not None:
            assert self._pool is not None
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._close_files()

    def _close_files(self) -> None:
        self._linked.close()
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
            except MemoryError:
                need = (stop - start) * 13 * 8 / 2**20
                raise InputError(
                    self.path,
                    where,
                    f"out of memory reading them ({need:,.1f} MiB of rows){memory_limit_text()}",
                ) from None
            except (OSError, RuntimeError, ValueError) as exc:  # HDF5 cannot read or inflate a chunk
                message = shown(str(exc).splitlines()[0], 300) if str(exc) else type(exc).__name__
                raise InputError(self.path, where, f"cannot be read ({message})") from None

        if direct is None:
            if name in self._guards:
                self._check_inflation(name, start, stop)
            guarded(lambda: self._datasets[name].read_direct(out, np.s_[start:stop]))
            return waited
        finish = guarded(lambda: direct.begin_into(start, stop, out, self._pool))
        return lambda: guarded(finish)

    def read(self, start: int, stop: int) -> StateChunk:
        """Rows ``start:stop``, checked; raises :class:`InputError` at the first bad row."""
        n = stop - start
        # One block for the chunk: the four (n, 3) datasets, then the diameters. Chunks read
        # directly inflate in the pool for every dataset at once, straight into their rows.
        try:
            block = np.empty(13 * n, dtype=np.float64)
        except MemoryError:
            raise InputError(
                self.path,
                f"rows {start} to {stop - 1}",
                f"out of memory ({13 * n * 8 / 2**20:,.1f} MiB of rows){memory_limit_text()}",
            ) from None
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
        changed = self._linked.changed()
        if changed is not None:
            raise InputError(
                shown(changed),
                "",
                "changed while it was being read (another process wrote to it): refused, nothing "
                "written; run again once the writer has closed it",
            )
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
            raise _cannot_create(path, exc) from None
        os.close(fd)
        self.temporary = Path(tmp)
        try:
            self._file = h5py.File(tmp, "w", rdcc_nbytes=WRITE_CACHE_BYTES)
        except OSError as exc:
            self.temporary.unlink(missing_ok=True)
            raise _cannot_create(path, exc) from None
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
