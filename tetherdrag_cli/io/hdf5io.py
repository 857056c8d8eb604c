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
  requested name.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..physics.segment import SegmentStates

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
#: by every HDF5 library; ``lzf`` is faster but needs h5py, PyTables or the LZF filter plugin.
COMPRESSION: dict[str, dict[str, Any]] = {
    "gzip": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
    "lzf": {"compression": "lzf", "shuffle": True},
    "none": {},
}
DEFAULT_COMPRESSION = "gzip"
#: Rows per HDF5 chunk of written datasets (768 KiB for (rows, 3) float64); fewer when the
#: file has fewer rows.
CHUNK_ROWS = 32768
#: Chunk cache per dataset [bytes] of written files: one chunk is enough for sequential
#: writes. Set explicitly because the library's default differs between HDF5 versions
#: (1 MiB in 1.x, 8 MiB in 2.0), and the cache of every dataset counts towards peak memory.
WRITE_CACHE_BYTES = 1 << 20
#: Chunk cache per dataset [bytes] of state files being read (their chunking is the user's).
READ_CACHE_BYTES = 4 << 20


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
            ds = group[name]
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
        self._file.close()

    def read(self, start: int, stop: int) -> StateChunk:
        """Rows ``start:stop``, checked; raises :class:`InputError` at the first bad row."""
        arrays = {
            name: np.asarray(self._datasets[name][start:stop], dtype=np.float64) for name in VECTOR_DATASETS
        }
        if self.has_diameter:
            diameter = np.asarray(self._datasets[DIAMETER_DATASET][start:stop], dtype=np.float64)
        else:
            assert self.default_diameter is not None
            diameter = np.full(stop - start, float(self.default_diameter))
        bad = first_bad_row(arrays, diameter, self.has_diameter)
        if bad is not None:
            dataset, row, message = bad
            raise InputError(self.path, f"{_name(dataset)} row {start + row}", message)
        states = SegmentStates(
            arrays["q_upper"], arrays["q_lower"], arrays["dq_upper"], arrays["dq_lower"], diameter
        )
        return StateChunk(start, states)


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

    Use as a context manager: leaving the block without :meth:`commit` (an exception, a
    KeyboardInterrupt, a SystemExit) closes and deletes the temporary file.

    Raises
    ------
    InputError
        If the directory of ``path`` does not exist or cannot be written.
    """

    def __init__(
        self,
        path: str | Path,
        n_rows: int,
        datasets: list[DatasetSpec],
        attrs: Mapping[str, Any],
        groups: Mapping[str, Mapping[str, Any]] | None = None,
        compression: str = DEFAULT_COMPRESSION,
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
        # A hidden name beside the target (same file system, so the rename is atomic), created
        # by h5py with mode "w-" (fails if it exists) and the permissions the umask gives.
        tmp = directory / f".{self.path.name}.{os.getpid()}.{secrets.token_hex(4)}.part"
        self.temporary = tmp
        self._committed = False
        self._file: Any = None
        try:
            self._file = h5py.File(tmp, "w-", rdcc_nbytes=WRITE_CACHE_BYTES)
        except OSError as exc:
            raise InputError(str(path), "", f"cannot write ({exc})") from None
        try:
            for key, value in attrs.items():
                self._file.attrs[key] = value
            options = COMPRESSION[compression]
            self._datasets: dict[str, Any] = {}
            for spec in datasets:
                ds = self._file.create_dataset(
                    spec.path,
                    shape=(n_rows, *spec.row_shape),
                    dtype=spec.dtype,
                    chunks=_chunks(n_rows, spec.row_shape),
                    **options,
                )
                for key, value in spec.attrs.items():
                    ds.attrs[key] = value
                self._datasets[spec.path.strip("/")] = ds
            for name, group_attrs in (groups or {}).items():
                group = self._file.require_group(name)
                for key, value in group_attrs.items():
                    group.attrs[key] = value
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

    def write(self, start: int, arrays: Mapping[str, NDArray[Any]]) -> None:
        """Write ``arrays`` (dataset path -> rows) at rows ``start:start + len(rows)``."""
        for name, rows in arrays.items():
            self._datasets[name.strip("/")][start : start + len(rows)] = rows

    def set_attrs(self, attrs: Mapping[str, Any]) -> None:
        """Set (or overwrite) attributes of the root group."""
        for key, value in attrs.items():
            self._file.attrs[key] = value

    def commit(self) -> None:
        """Close the file and rename it to the requested path."""
        self._file.close()
        os.replace(self.temporary, self.path)
        self._committed = True

    def _discard(self) -> None:
        try:
            if self._file is not None:
                self._file.close()
        finally:
            self.temporary.unlink(missing_ok=True)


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


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same existing file (or the same path)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return pa.resolve() == pb.resolve()
