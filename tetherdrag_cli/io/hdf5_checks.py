"""What a state file must be before any of its data is read (``docs/hdf5-format.md``, "What is
refused and why"), so that no data that is not there reads as the fill value, nothing blocks on a
FIFO, no link loops, and no chunk inflates beyond a bound.

- :class:`LinkedFiles` resolves a path of a state file link by link: soft links followed here (at
  most :data:`MAX_LINK_HOPS`), external links only to regular HDF5 files, looked for where HDF5
  looks for them (:func:`search_path`); every file is opened once and watched, so that a file
  written by another process while it is read is noticed (:meth:`LinkedFiles.changed`).
- :meth:`LinkedFiles.check_stored` refuses a dataset that is not all there: chunks not written,
  a contiguous dataset never written or cut off by the end of the file, external raw files
  missing or short, a virtual dataset with a missing source or a part no source maps; and
  chunks too large to read in bounded memory (:data:`MAX_CHUNK_BYTES`).
- :class:`InflateGuard` inflates, counting and in bounded pieces, the deflated chunks that HDF5
  will inflate itself (its filter grows its buffer until the stream ends), so that a chunk that
  inflates beyond its size is refused before HDF5 allocates it.
"""

from __future__ import annotations

import itertools
import math
import os
import stat
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..errors import InputError, printable
from .hdf5_codec import FILTER_DEFLATE, inflated_size_within
from .inputs import file_kind as inputs_file_kind

#: Soft and external links followed on the way to one object, as HDF5's own default (``nlinks``).
MAX_LINK_HOPS = 16
#: Largest chunk read [bytes, uncompressed]: HDF5 and the direct reader hold whole chunks, a few
#: per dataset at a time (the documented peak memory of a batch holds up to this size).
MAX_CHUNK_BYTES = 16 << 20
#: Virtual datasets within virtual datasets followed (a virtual dataset mapping itself loops).
MAX_VIRTUAL_DEPTH = 4
#: Blocks (or points) of one virtual dataset's mappings, and cells of the grid that checks that
#: they cover the dataset: beyond these a mapping is too fragmented to check.
MAX_MAPPING_BLOCKS = 65536
MAX_COVERAGE_CELLS = 1 << 24
#: The filters whose stored bytes HDF5 undoes before inflating (fletcher32 only strips 4 bytes).
FILTER_FLETCHER32 = 3
#: What a stored chunk may exceed its uncompressed size by (deflate's framing, a checksum).
CHUNK_SLACK_BYTES = 4096


def shown(name: object, limit: int = 120) -> str:
    """An HDF5 name or a file name as a message shows it: through the one sanitiser
    (:func:`~tetherdrag_cli.errors.printable`: control characters escaped), at most ``limit``
    characters."""
    text = printable(str(name))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def file_kind(mode: int) -> str:
    """``a FIFO``, ``a socket``, ... for a file that is not a regular file or a directory."""
    return inputs_file_kind(mode, "not a regular file")


def _signature(info: os.stat_result) -> tuple[int, int, int, int]:
    return (info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns)


def file_descriptor(file: Any) -> int | None:
    """HDF5's own descriptor of an open h5py file, or None where its driver has none."""
    try:
        if file.driver == "sec2":
            return int(file.id.get_vfd_handle())
    except (OSError, ValueError, TypeError):  # pragma: no cover - no descriptor
        pass
    return None  # pragma: no cover - another driver


def file_stat(file: Any, fd: int | None = None) -> os.stat_result:
    """``fstat`` of HDF5's own descriptor of an open h5py file (the file it reads, even if its
    name now names another; ``fd`` when the caller knows it), or ``stat`` of its name where the
    driver has no descriptor."""
    fd = file_descriptor(file) if fd is None else fd
    if fd is not None:
        return os.fstat(fd)
    return os.stat(file.filename)  # pragma: no cover - another driver


def _extpath(primary: str) -> str:
    """HDF5's directory of a file for the files it names (``H5_build_extpath``)."""
    directory = os.path.dirname(primary)
    return directory if os.path.isabs(primary) else os.path.join(os.getcwd(), directory)


def expand_prefix(prefix: str | None, primary: str) -> str | None:
    """A search prefix as HDF5 applies it: none for ``""`` and ``"."``, ``${ORIGIN}`` the
    directory of ``primary``."""
    if not prefix or prefix == ".":
        return None
    if prefix.startswith("${ORIGIN}"):
        return _extpath(primary) + prefix[len("${ORIGIN}") :]
    return prefix


def search_path(name: str, primary: str, variable: str, prefix: str | None) -> list[str]:
    """Where HDF5 looks for the file ``name`` that an external link (``variable`` =
    ``HDF5_EXT_PREFIX``) or a virtual dataset (``HDF5_VDS_PREFIX``) of the file ``primary``
    names, in HDF5's order (``H5F_prefix_open_file``): the name itself if absolute (then only
    its last component), under each directory of ``variable``, under ``prefix``, beside
    ``primary`` (as opened and as resolved), and relative to the working directory."""
    candidates = []
    base = name
    if os.path.isabs(name):
        candidates.append(name)
        base = os.path.basename(name)
    candidates += [os.path.join(p, base) for p in os.environ.get(variable, "").split(":") if p]
    if prefix:
        candidates.append(os.path.join(prefix, base))
    candidates += [
        os.path.join(_extpath(primary), base),
        base,
        os.path.join(os.path.dirname(os.path.realpath(primary)), base),
    ]
    return list(dict.fromkeys(candidates))


def _max_open_files() -> int:
    """Files :class:`LinkedFiles` may open: half the process's limit (HDF5 opens more), at least 8."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):  # pragma: no cover - not POSIX
        return 512
    return 512 if soft == resource.RLIM_INFINITY else max(8, soft // 2)


def memory_limit_text() -> str:
    """``"; the process may use at most N MiB (ulimit -v)"`` when it has such a limit."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, OSError, ValueError):  # pragma: no cover - not POSIX
        return ""
    if soft == resource.RLIM_INFINITY:
        return ""
    return f"; the process may use at most {soft / 2**20:,.0f} MiB (ulimit -v)"


def open_for_reading(path: str, cache_bytes: int) -> Any:
    """The state file ``path`` opened for reading (``cache_bytes`` of chunk cache per dataset),
    once it is known to be a regular HDF5 file (a FIFO would block the open). A file another process holds open for writing is refused: HDF5's
    file lock, or the mark a writer leaves in a file of the newer format (SWMR or not)."""
    from pathlib import Path

    import h5py

    p = Path(path)
    try:
        info = os.stat(p)
    except FileNotFoundError:
        if p.is_symlink():
            raise InputError(path, "", f"a dangling symbolic link (to {os.readlink(p)!r})") from None
        raise InputError(path, "", "file not found") from None
    except (OSError, ValueError) as exc:
        raise InputError(path, "", f"cannot open ({getattr(exc, 'strerror', None) or exc})") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(path, "", "is a directory, not an HDF5 state file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(path, "", f"not a regular file ({file_kind(info.st_mode)}), not an HDF5 state file")
    if not os.access(p, os.R_OK):
        raise InputError(path, "", "cannot open (permission denied)")
    if not h5py.is_hdf5(path):
        raise InputError(path, "", "not an HDF5 file")
    try:
        return h5py.File(path, "r", rdcc_nbytes=cache_bytes)
    except OSError as exc:
        text = str(exc)
        if "unable to lock file" in text:
            raise InputError(
                path,
                "",
                "is open for writing by another process (HDF5's file lock): run again once it is closed",
            ) from None
        if "already open for write" in text:
            raise InputError(
                path,
                "",
                "is marked as open for writing (a writer is running, SWMR or not, or one ended "
                "without closing it: then 'h5clear -s FILE' clears the mark)",
            ) from None
        first = text.strip().splitlines()[0] if text.strip() else type(exc).__name__
        raise InputError(path, "", f"cannot open ({shown(first, 300)})") from None


class LinkedFiles:
    """The files a state file's datasets come from: the state file itself, the targets of its
    external links and the sources of its virtual datasets, each checked before it is opened,
    opened once, watched for writes by another process and closed together.

    Parameters
    ----------
    path : str
        The state file as given (the source of every message).
    file : h5py.File
        The state file, open.
    cache_bytes : int
        Chunk cache per dataset [bytes] of the files opened here.
    """

    def __init__(self, path: str, file: Any, cache_bytes: int) -> None:
        self.path = path
        self.cache_bytes = cache_bytes
        self._by_inode: dict[tuple[int, int], Any] = {}
        self._watched: list[tuple[str, Any, int | None, tuple[int, int, int, int]]] = []
        self._own: list[Any] = []
        self._named: dict[tuple[str, str], Any] = {}
        self._chunk_sets: dict[tuple[int, int, str], tuple[np.ndarray, str]] = {}
        self.max_files = _max_open_files()
        self._add(file.filename, file)

    def _add(self, name: str, file: Any) -> None:
        fd = file_descriptor(file)  # asked of h5py once: about 0.5 ms a call
        info = file_stat(file, fd)
        self._by_inode[(info.st_dev, info.st_ino)] = file
        self._watched.append((name, file, fd, _signature(info)))

    def changed(self) -> str | None:
        """The name of the first file that changed (size, time of the last write) since it was
        opened, or None."""
        for name, file, fd, signature in self._watched:
            try:
                now = _signature(file_stat(file, fd))
            except (OSError, ValueError):
                return name
            if now != signature:
                return name
        return None

    def close(self) -> None:
        """Close the files opened here (not the state file)."""
        while self._own:
            try:
                self._own.pop().close()
            except Exception:  # pragma: no cover - closing what is read only
                pass

    def stored_chunks(self, dataset: Any, chunks: tuple[int, ...], chunk_bytes: int, key: str) -> np.ndarray:
        """The stored chunks of a dataset (:func:`_chunks_of`, once per dataset), or its problem."""
        info = file_stat(dataset.file)
        name = (info.st_dev, info.st_ino, dataset.name)
        if name not in self._chunk_sets:
            self._chunk_sets[name] = _chunks_of(dataset, chunks, chunk_bytes)
        stored, problem = self._chunk_sets[name]
        if problem:
            raise self.fail(key, problem)
        return stored

    def fail(self, key: str, message: str) -> InputError:
        return InputError(self.path, key, message)

    def open_named(self, primary: str, name: str, variable: str, prefix: str | None, key: str) -> Any:
        """The HDF5 file that ``name`` (in the file ``primary``) names, opened, or None when no
        candidate is an HDF5 file. A candidate that exists and is not a regular file or a
        directory (a FIFO would block the open) is refused before anything is opened."""
        import h5py

        if (primary, name) in self._named:
            return self._named[primary, name]
        found: tuple[str, os.stat_result] | None = None
        for candidate in search_path(name, primary, variable, prefix):
            try:
                info = os.stat(candidate)
            except (OSError, ValueError):  # missing, a loop of symbolic links, a NUL byte
                continue
            if stat.S_ISDIR(info.st_mode):
                continue
            if not stat.S_ISREG(info.st_mode):
                raise self.fail(
                    key,
                    f"{shown(name)!r} would be looked for at {shown(candidate)!r}, which is "
                    f"{file_kind(info.st_mode)}, not a regular file: refused, not opened",
                )
            if found is None and os.access(candidate, os.R_OK) and h5py.is_hdf5(candidate):
                found = (candidate, info)
        if found is None:
            return None
        candidate, info = found
        known = self._by_inode.get((info.st_dev, info.st_ino))
        if known is not None:
            self._named[primary, name] = known
            return known
        if len(self._own) >= self.max_files:
            raise self.fail(
                key,
                f"its links name more than {self.max_files} files, half of what this process may open (ulimit -n)",
            )
        try:
            file = h5py.File(candidate, "r", rdcc_nbytes=self.cache_bytes)
        except OSError as exc:
            raise self.fail(key, f"{shown(candidate)!r} cannot be opened ({_first_line(exc)})") from None
        self._own.append(file)
        self._add(candidate, file)
        self._named[primary, name] = file
        return file

    def resolve(self, start: Any, path: str, key: str, hops: int = 0) -> tuple[Any, int]:
        """The object at ``path`` (absolute, or relative to the group ``start``) and the links
        followed so far; each link on the way is looked at before it is followed."""
        import h5py

        node = start.file["/"] if path.startswith("/") else start
        for part in (p for p in path.split("/") if p and p != "."):
            if not isinstance(node, h5py.Group):
                raise self.fail(key, f"a link through {shown(node.name)!r}, which is not a group")
            try:
                link = node.get(part, getlink=True)
            except (KeyError, OSError, RuntimeError, TypeError, ValueError) as exc:
                raise self.fail(key, f"an unreadable link ({_first_line(exc)})") from None
            if link is None:
                raise self.fail(key, f"a dangling link (to {shown(path)!r})" if hops else "missing")
            if isinstance(link, h5py.HardLink):
                try:
                    node = node[part]
                except (KeyError, OSError, RuntimeError, TypeError, ValueError) as exc:
                    raise self.fail(key, f"cannot be opened ({_first_line(exc)})") from None
                continue
            hops += 1
            if hops > MAX_LINK_HOPS:
                raise self.fail(key, f"a soft-link loop (more than {MAX_LINK_HOPS} links in a row)")
            if isinstance(link, h5py.SoftLink):
                node, hops = self.resolve(node, str(link.path), key, hops)
            elif isinstance(link, h5py.ExternalLink):
                target = self.open_named(node.file.filename, str(link.filename), "HDF5_EXT_PREFIX", None, key)
                if target is None:
                    where = shown(f"{link.filename}:{link.path}")
                    raise self.fail(key, f"a dangling link (to {where!r})")
                node, hops = self.resolve(target["/"], str(link.path), key, hops)
            else:  # pragma: no cover - h5py knows no other kind
                raise self.fail(key, "a link of a user-defined class: not followed")
        return node, hops

    def check_stored(
        self, dataset: Any, key: str, box: tuple[tuple[int, ...], ...] | None = None, depth: int = 0
    ) -> None:
        """Refuse ``dataset`` (within ``box``, lower and upper corners; all of it by default)
        unless every element of it is stored: see the module's docstring."""
        import h5py

        shape = tuple(int(n) for n in dataset.shape or ())
        box = box or (tuple(0 for _ in shape), shape)
        if any(lo >= hi for lo, hi in zip(*box, strict=True)):
            return
        layout = dataset.id.get_create_plist().get_layout()
        if layout == h5py.h5d.VIRTUAL:
            if depth >= MAX_VIRTUAL_DEPTH:
                message = f"virtual datasets nested more than {MAX_VIRTUAL_DEPTH} deep (or a loop)"
                raise _TooDeep(self.path, key, message)
            VirtualCheck(self, dataset, key, depth).check(box)
        elif layout == h5py.h5d.CHUNKED:
            _check_chunks(self, dataset, key, box)
        elif layout == h5py.h5d.CONTIGUOUS:
            _check_contiguous(self, dataset, key)
        guard = InflateGuard.open(dataset)
        if depth > 0 and guard is not None:  # a source HDF5 reads itself: inflated here first
            guard.check(box, lambda message: self.fail(key, message))


class _TooDeep(InputError):
    """Virtual datasets nested too deep: said once, not once per level."""


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return shown(text.splitlines()[0], 300) if text else type(exc).__name__


def _item_bytes(dataset: Any) -> int:
    return int(dataset.id.get_type().get_size())


def _check_contiguous(files: LinkedFiles, dataset: Any, key: str) -> None:
    """A contiguous dataset: written (allocated), inside its file, or in external raw files
    that exist, are regular and are long enough."""
    needed = math.prod(int(n) for n in dataset.shape) * _item_bytes(dataset)
    plist = dataset.id.get_create_plist()
    if plist.get_external_count() > 0:
        _check_external(files, dataset, key, plist, needed)
        return
    stored = int(dataset.id.get_storage_size())
    if stored < needed:
        raise files.fail(
            key,
            f"declared {tuple(dataset.shape)} but nothing of it is stored ({stored:,} of {needed:,} "
            "bytes): it would read as its fill value",
        )
    offset = dataset.id.get_offset()
    size = file_stat(dataset.file).st_size
    if offset is not None and int(offset) + needed > size:
        raise files.fail(
            key,
            f"stored beyond the end of the file (bytes {int(offset):,} to {int(offset) + needed:,} of {size:,}): truncated",
        )


def _check_external(files: LinkedFiles, dataset: Any, key: str, plist: Any, needed: int) -> None:
    from h5py import h5f

    prefix = os.environ.get("HDF5_EXTFILE_PREFIX") or _decoded(
        dataset.id.get_access_plist().get_efile_prefix()
    )
    directory = expand_prefix(prefix, dataset.file.filename)
    left = needed
    for index in range(plist.get_external_count()):
        if left <= 0:
            break
        raw_name, offset, size = plist.get_external(index)
        name = _decoded(raw_name)
        path = name if directory is None or os.path.isabs(name) else os.path.join(directory, name)
        take = left if size == h5f.UNLIMITED else min(int(size), left)
        try:
            info = os.stat(path)
        except (OSError, ValueError):
            raise files.fail(key, f"its external raw data file {shown(path)!r} is missing") from None
        if not stat.S_ISREG(info.st_mode):
            raise files.fail(
                key,
                f"its external raw data file {shown(path)!r} is {file_kind(info.st_mode)}, not a regular file: refused, not opened",
            )
        if info.st_size < int(offset) + take:
            raise files.fail(
                key,
                f"its external raw data file {shown(path)!r} has {info.st_size:,} bytes, it should "
                f"hold {take:,} from byte {int(offset):,}: the rest would read as zeros",
            )
        left -= take
    if left > 0:
        raise files.fail(key, f"its external raw data files hold {needed - left:,} of its {needed:,} bytes")


def _decoded(value: Any) -> str:
    return value.decode("utf-8", "surrogateescape") if isinstance(value, bytes) else str(value or "")


def _check_chunks(files: LinkedFiles, dataset: Any, key: str, box: tuple[tuple[int, ...], ...]) -> None:
    """A chunked dataset: chunks of at most :data:`MAX_CHUNK_BYTES`, every chunk within ``box``
    stored, each inside its file and not larger than it may be."""
    chunks = tuple(int(c) for c in dataset.chunks)
    chunk_bytes = math.prod(chunks) * _item_bytes(dataset)
    if chunk_bytes > MAX_CHUNK_BYTES:
        raise files.fail(
            key,
            f"chunks of {chunk_bytes / 2**20:,.1f} MiB {chunks} are larger than the "
            f"{MAX_CHUNK_BYTES >> 20} MiB read at a time; rewrite it with smaller chunks "
            "(e.g. h5repack -l CHUNK=32768x3 IN OUT)",
        )
    grid = [-(-int(n) // c) for n, c in zip(dataset.shape, chunks, strict=True)]
    if math.prod(grid) >= 2**62:
        raise files.fail(key, f"a grid of {math.prod(grid):,} chunks: too many to check")
    stored = files.stored_chunks(dataset, chunks, chunk_bytes, key)
    ranges = [range(lo // c, (hi - 1) // c + 1) for lo, hi, c in zip(*box, chunks, strict=True)]
    required = math.prod(len(r) for r in ranges)
    index = np.unravel_index(stored, grid) if stored.size else [np.zeros(0, dtype=np.int64)] * len(grid)
    inside = np.ones(stored.size, dtype=bool)
    for axis, r in zip(index, ranges, strict=True):
        inside &= (axis >= r.start) & (axis < r.stop)
    found = int(inside.sum())
    if found == required:
        return
    # The first missing chunk in row-major order comes within found + 1 steps.
    present = {tuple(int(a[k]) for a in index) for k in np.flatnonzero(inside)}
    missing = next(i for i in _row_major(ranges) if i not in present)
    row = missing[0] * chunks[0]
    raise files.fail(
        key,
        f"only {found:,} of its {required:,} chunks are stored (the first missing one holds rows "
        f"{row:,} to {min(row + chunks[0], box[1][0]) - 1:,}): they would read as its fill value",
    )


def _row_major(ranges: list[range]) -> Iterator[tuple[int, ...]]:
    """The indices of the grid ``ranges`` in row-major order, lazily (``itertools.product``
    would first hold every range whole: 33 million numbers for a dataset of 2^40 rows)."""
    if not ranges:
        yield ()
        return
    for first in ranges[0]:
        for rest in _row_major(ranges[1:]):
            yield (first, *rest)


def _chunks_of(dataset: Any, chunks: tuple[int, ...], chunk_bytes: int) -> tuple[np.ndarray, str]:
    """The stored chunks of a dataset, by their row-major index in its grid of chunks (sorted,
    8 bytes each), and the first problem of one (stored larger than it may be, or beyond the
    end of its file), ``""`` if none."""
    from array import array

    grid = [-(-int(n) // c) for n, c in zip(dataset.shape, chunks, strict=True)]
    stored = array("q")
    problems: list[str] = []
    file_size = file_stat(dataset.file).st_size
    limit = chunk_bytes + chunk_bytes // 16 + CHUNK_SLACK_BYTES

    def visit(info: Any) -> None:
        offset = tuple(int(o) for o in info.chunk_offset)
        linear = 0
        for o, c, n in zip(offset, chunks, grid, strict=True):
            linear = linear * n + o // c
        stored.append(linear)
        if not problems and int(info.size) > limit:
            problems.append(
                f"its chunk at {offset} stores {int(info.size):,} bytes, more than the {chunk_bytes:,} it holds"
            )
        elif not problems and int(info.byte_offset) + int(info.size) > file_size:
            problems.append(f"its chunk at {offset} lies beyond the end of the file: truncated")

    dataset.id.chunk_iter(visit)
    # Sorted and without repeats, as np.unique gives them (which imports numpy.ma: 10-16 ms of
    # every batch run's start).
    indices = np.sort(np.frombuffer(stored, dtype=np.int64))
    if indices.size > 1:
        indices = indices[np.concatenate(([True], indices[1:] != indices[:-1]))]
    return indices, problems[0] if problems else ""


class VirtualCheck:
    """The checks of a virtual dataset: every mapping's source file found (a regular HDF5
    file), its source dataset there and large enough, itself all stored; the mappings together
    cover the dataset (an element no mapping reaches reads as the fill value)."""

    def __init__(self, files: LinkedFiles, dataset: Any, key: str, depth: int) -> None:
        self.files = files
        self.dataset = dataset
        self.key = key
        self.depth = depth

    def fail(self, message: str) -> InputError:
        return self.files.fail(self.key, f"a virtual dataset {message}")

    def check(self, box: tuple[tuple[int, ...], ...]) -> None:
        plist = self.dataset.id.get_create_plist()
        shape = tuple(int(n) for n in self.dataset.shape)
        lows, highs = [], []
        count = plist.get_virtual_count()
        if count > MAX_MAPPING_BLOCKS:
            raise self.fail(f"of {count:,} mappings, more than the {MAX_MAPPING_BLOCKS:,} checked")
        for index in range(count):
            file_name = _decoded(plist.get_virtual_filename(index))
            dataset_name = _decoded(plist.get_virtual_dsetname(index))
            if "%" in file_name or "%" in dataset_name:
                raise self.fail(
                    f"whose mapping {index} names its sources by a pattern ({shown(file_name)!r}): not read"
                )
            low, high = self.boxes(plist.get_virtual_vspace(index), shape)
            if not _overlaps(low, high, box):
                continue
            lows.append(low)
            highs.append(high)
            self.check_source(plist, index, file_name, dataset_name)
        low = np.concatenate(lows) if lows else np.zeros((0, len(shape)), dtype=np.int64)
        high = np.concatenate(highs) if highs else low
        if not self.covers(low, high, box):
            raise self.fail("whose mappings leave part of it unmapped: it would read as its fill value")

    def check_source(self, plist: Any, index: int, file_name: str, dataset_name: str) -> None:
        """The source of mapping ``index``: found, a dataset, large enough, all stored."""
        import h5py

        own = self.dataset.file
        if file_name == ".":
            source_file = own
        else:
            prefix = os.environ.get("HDF5_VDS_PREFIX") or _decoded(
                self.dataset.id.get_access_plist().get_virtual_prefix()
            )
            source_file = self.files.open_named(
                own.filename, file_name, "HDF5_VDS_PREFIX", expand_prefix(prefix, own.filename), self.key
            )
            if source_file is None:
                raise self.fail(
                    f"whose source file {shown(file_name)!r} is missing: it would read as its fill value"
                )
        try:
            source, _ = self.files.resolve(source_file["/"], dataset_name, self.key)
        except InputError as exc:
            raise self.fail(
                f"whose source {shown(dataset_name)!r} in {shown(file_name)!r} is {exc.message}"
            ) from None
        if not isinstance(source, h5py.Dataset):
            raise self.fail(f"whose source {shown(dataset_name)!r} in {shown(file_name)!r} is not a dataset")
        source_shape = tuple(int(n) for n in source.shape or ())
        selection = plist.get_virtual_srcspace(index)
        if selection.get_select_type() == h5py.h5s.SEL_ALL:
            needed = plist.get_virtual_vspace(index).get_select_npoints()
            if math.prod(source_shape) < needed:
                raise self.fail(
                    f"whose source {shown(dataset_name)!r} in {shown(file_name)!r} holds {math.prod(source_shape):,} of the {needed:,} values mapped"
                )
            box = (tuple(0 for _ in source_shape), source_shape)
        else:
            low, high = self.boxes(selection, source_shape, clip=False)
            box = (tuple(int(v) for v in low.min(axis=0)), tuple(int(v) for v in high.max(axis=0)))
            if len(box[1]) != len(source_shape) or any(
                h > n for h, n in zip(box[1], source_shape, strict=True)
            ):
                raise self.fail(
                    f"whose source {shown(dataset_name)!r} in {shown(file_name)!r} has shape {source_shape}, smaller than its mapping"
                )
        try:
            self.files.check_stored(source, self.key, box, self.depth + 1)
        except _TooDeep:
            raise
        except InputError as exc:
            raise self.fail(
                f"whose source {shown(dataset_name)!r} in {shown(file_name)!r}: {exc.message}"
            ) from None

    def boxes(self, space: Any, extent: tuple[int, ...], clip: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The blocks of a selection as lower and upper corners (upper exclusive), (n, rank)."""
        from h5py import h5s

        kind = space.get_select_type()
        rank = len(extent)
        if kind == h5s.SEL_ALL:
            return np.zeros((1, rank), dtype=np.int64), np.array([extent], dtype=np.int64)
        if kind == h5s.SEL_NONE:
            return np.zeros((0, rank), dtype=np.int64), np.zeros((0, rank), dtype=np.int64)
        if kind == h5s.SEL_POINTS:
            if space.get_select_npoints() > MAX_MAPPING_BLOCKS:
                raise self.fail(
                    f"whose mapping selects more than {MAX_MAPPING_BLOCKS:,} single points: too fragmented to check"
                )
            points = np.asarray(space.get_select_elem_pointlist(), dtype=np.int64).reshape(-1, rank)
            return points, points + 1
        if space.is_regular_hyperslab():
            start, stride, count, block = space.get_regular_hyperslab()
            if h5s.UNLIMITED in count or h5s.UNLIMITED in block:
                raise self.fail("of unlimited extent (its sources grow): not read")
            if all(c == 1 or s == b for s, c, b in zip(stride, count, block, strict=True)):
                high = [lo + (c - 1) * s + b for lo, s, c, b in zip(start, stride, count, block, strict=True)]
                if clip:
                    high = [min(h, n) for h, n in zip(high, extent, strict=True)]
                return np.array([start], dtype=np.int64), np.array([high], dtype=np.int64)
        if space.get_select_hyper_nblocks() > MAX_MAPPING_BLOCKS:
            raise self.fail(
                f"whose mapping has more than {MAX_MAPPING_BLOCKS:,} blocks: too fragmented to check"
            )
        blocks = np.asarray(space.get_select_hyper_blocklist(), dtype=np.int64).reshape(-1, 2, rank)
        return blocks[:, 0, :], blocks[:, 1, :] + 1

    def covers(self, low: np.ndarray, high: np.ndarray, box: tuple[tuple[int, ...], ...]) -> bool:
        """Whether the blocks (``low``, ``high``) cover ``box``: the blocks marked on the grid of
        their distinct edges (a difference array summed along every axis)."""
        rank = len(box[0])
        lo = np.maximum(low, np.array(box[0], dtype=np.int64))
        hi = np.minimum(high, np.array(box[1], dtype=np.int64))
        keep = (lo < hi).all(axis=1)
        lo, hi = lo[keep], hi[keep]
        if not len(lo):
            return False
        edges = [np.unique(np.concatenate([[box[0][d], box[1][d]], lo[:, d], hi[:, d]])) for d in range(rank)]
        if math.prod(len(e) for e in edges) > MAX_COVERAGE_CELLS or rank > 8:
            raise self.fail("whose mappings are too fragmented to check")
        marks = np.zeros([len(e) for e in edges], dtype=np.int64)
        first = [np.searchsorted(edges[d], lo[:, d]) for d in range(rank)]
        after = [np.searchsorted(edges[d], hi[:, d]) for d in range(rank)]
        for corner in itertools.product((0, 1), repeat=rank):
            index = tuple(after[d] if c else first[d] for d, c in enumerate(corner))
            np.add.at(marks, index, -1 if sum(corner) % 2 else 1)
        for d in range(rank):
            marks = np.cumsum(marks, axis=d)
        return bool((marks[tuple(slice(0, len(e) - 1) for e in edges)] > 0).all())


def _overlaps(low: np.ndarray, high: np.ndarray, box: tuple[tuple[int, ...], ...]) -> bool:
    if not len(low):
        return False
    return bool(((low < np.array(box[1])) & (high > np.array(box[0]))).all(axis=1).any())


class InflateGuard:
    """The deflated chunks of a dataset that HDF5 inflates itself, inflated here first in
    bounded pieces (:func:`~.hdf5_codec.inflated_size_within`, nothing kept) and refused if they
    inflate beyond their uncompressed size; each chunk once."""

    def __init__(self, dataset: Any, deflate_bit: int, limit: int) -> None:
        self.dataset = dataset
        self.deflate_bit = deflate_bit
        self.limit = limit
        self.chunks = tuple(int(c) for c in dataset.chunks)
        self.checked: set[tuple[int, ...]] = set()

    @staticmethod
    def open(dataset: Any) -> InflateGuard | None:
        """A guard for a chunked dataset whose filters deflate, else None."""
        if dataset.chunks is None:
            return None
        plist = dataset.id.get_create_plist()
        filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
        if FILTER_DEFLATE not in filters:
            return None
        position = filters.index(FILTER_DEFLATE)
        chunk_bytes = math.prod(int(c) for c in dataset.chunks) * _item_bytes(dataset)
        return (
            InflateGuard(dataset, position, chunk_bytes + CHUNK_SLACK_BYTES)
            if all(f == FILTER_FLETCHER32 for f in filters[position + 1 :])
            and filters.count(FILTER_DEFLATE) == 1
            else _Unguardable(dataset)
        )

    def check_rows(self, start: int, stop: int, fail: Any) -> None:
        """Check the chunks holding rows ``start:stop`` (every column)."""
        shape = tuple(int(n) for n in self.dataset.shape)
        self.check(((start, *(0 for _ in shape[1:])), (stop, *shape[1:])), fail)

    def check(self, box: tuple[tuple[int, ...], ...], fail: Any) -> None:
        """Check the chunks within ``box``; ``fail(message)`` is the error to raise."""
        ranges = [range(lo // c, (hi - 1) // c + 1) for lo, hi, c in zip(*box, self.chunks, strict=True)]
        for index in _row_major(ranges):
            if index in self.checked:
                continue
            offset = tuple(i * c for i, c in zip(index, self.chunks, strict=True))
            mask, data = self.dataset.id.read_direct_chunk(offset)
            if not mask & (1 << self.deflate_bit) and not inflated_size_within(bytes(data), self.limit):
                raise fail(
                    f"its chunk at {offset} inflates to more than the {self.limit - CHUNK_SLACK_BYTES:,} bytes it holds (a deflate bomb?)"
                )
            self.checked.add(index)


class _Unguardable(InflateGuard):
    """Deflate among filters whose stored bytes are not a deflate stream: refused."""

    def __init__(self, dataset: Any) -> None:
        super().__init__(dataset, 0, 0)

    def check(self, box: tuple[tuple[int, ...], ...], fail: Any) -> None:
        raise fail(
            "its filters deflate twice, or after another filter than fletcher32: not read "
            "(the size its chunks inflate to cannot be checked first)"
        )
