"""The primitives of writing a file, each in one place: every writer of the tool is built on them.

- :func:`same_file`: whether two paths name one file (a link, a hard link, the same path).
- :func:`is_no_space`: whether an error means a full disk, a quota or a file-size limit, as
  Python (``errno``) or a library (HDF5's messages) reports it.
- :func:`handlers_installed` and :func:`signals_held`: signal handlers swapped for a block (in
  the main thread only), and SIGINT, SIGTERM and SIGHUP held back while files are renamed.
- :func:`fsync_path`, :func:`current_umask`, :func:`file_mode`.
- :func:`temporary_beside`, :func:`publish` and :func:`write_atomically`: a file written to a temporary file
  created by :func:`tempfile.mkstemp` in the target's directory (an unpredictable name, created
  exclusively, so a planted link is never followed; missing directories are created), fsynced,
  given the mode ``0o666 & ~umask`` (0644 under the usual umask) and renamed over the target.
  The temporary's name is the target's, shortened where needed so that it never exceeds the
  file system's limit on a name (:func:`name_max`): every name the system accepts as a file
  can be written.
- :func:`path_problem`: why a path cannot be a file here (a name longer than
  :func:`name_max`, a path longer than :func:`path_max` once its temporary is made), or ``None``.

The policy (which outputs are refused, the messages) is :mod:`tetherdrag_cli.io.outputs`'s.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeAlias

PathLike: TypeAlias = "str | os.PathLike[str]"

#: ``errno`` values that mean the file cannot grow: no space, the file-size limit, the quota.
NO_SPACE_ERRNOS = frozenset(
    code for code in (errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", None)) if code is not None
)
#: The same errors in the messages of libraries (HDF5) that report them without an ``errno``,
#: compared in lower case: ENOSPC is 28, EFBIG 27 and EDQUOT 122 on Linux.
NO_SPACE_TEXTS = ("no space left", "file too large", "quota", "errno = 28", "errno = 27", "errno = 122")
#: The signals that stop the tool (SIGHUP: the terminal was closed), where the system has them.
STOP_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
#: The limits on a file's name and on a path [bytes] where the system does not tell (Linux's).
FALLBACK_NAME_MAX = 255
FALLBACK_PATH_MAX = 4096
#: What a temporary file's name adds to the target's: ``.`` + ``.`` + 8 random characters
#: (:func:`tempfile.mkstemp`'s) + ``.part``.
TEMPORARY_EXTRA = len("..") + 8 + len(".part")


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_dev, st.st_ino


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether two paths name the same file: where both exist, the same device and inode (a
    symbolic or a hard link); else the same path once resolved (a dangling link included).

    Examples
    --------
    >>> same_file("cases/../cases/note-worked-example.toml", "cases/note-worked-example.toml")
    True
    >>> same_file("cases/note-worked-example.toml", "cases/missing.toml")
    False
    """
    pa, pb = Path(a), Path(b)
    ia, ib = _identity(pa), _identity(pb)
    if ia is not None and ia == ib:
        return True
    return os.path.realpath(pa) == os.path.realpath(pb)


def is_no_space(exc: BaseException) -> bool:
    """Whether ``exc`` (an ``OSError`` from Python, an ``OSError`` or ``RuntimeError`` from HDF5
    through h5py, ...) means a full disk, a quota or the file-size limit.

    Examples
    --------
    >>> is_no_space(OSError(errno.ENOSPC, "No space left on device"))
    True
    >>> is_no_space(RuntimeError("Can't write data (file write failed: errno = 27, ...)"))
    True
    >>> is_no_space(PermissionError(errno.EACCES, "Permission denied"))
    False
    """
    if isinstance(exc, OSError) and exc.errno in NO_SPACE_ERRNOS:
        return True
    text = str(exc).lower()
    return any(t in text for t in NO_SPACE_TEXTS)


@contextlib.contextmanager
def handlers_installed(handlers: Mapping[int, Any]) -> Iterator[None]:
    """Install signal handlers (signal number -> handler) for the block, then restore the old ones.

    Python sets handlers in the main thread only: elsewhere nothing is installed and the block
    runs with the handlers as they are.
    """
    previous: dict[int, Any] = {}
    try:
        for number, handler in handlers.items():
            previous[number] = signal.signal(number, handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back while renames or cleanup run, then deliver them.

    The handlers are swapped (not the signal mask: another thread, numpy's, would still take
    the signal and Python would run the handler here), so this works in the main thread only;
    elsewhere it does nothing.
    """
    caught: list[int] = []

    def defer(signum: int, frame: Any) -> None:
        caught.append(signum)

    try:
        with handlers_installed(dict.fromkeys(STOP_SIGNALS, defer)):
            yield
    finally:
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)


def fsync_path(path: PathLike) -> None:
    """Flush a file (or a directory: its entries, the renames) to the disk, by its name."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def current_umask() -> int:
    """The process's umask, read without changing it where the system tells (Linux)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode of every written file: ``0o666 & ~umask`` (0644 under the usual umask 022)."""
    return 0o666 & ~current_umask()


def _existing_directory(path: Path) -> Path:
    """``path`` or its nearest existing ancestor, where the file system's limits are asked."""
    here = Path(os.path.abspath(path))
    while not here.is_dir() and here.parent != here:
        here = here.parent
    return here


def _limit(directory: PathLike, name: str, fallback: int) -> int:
    try:
        value = os.pathconf(_existing_directory(Path(directory)), name)
    except (OSError, ValueError):
        return fallback
    return value if value > 0 else fallback


def name_max(directory: PathLike) -> int:
    """The longest name [bytes] of a file in ``directory`` (or in its nearest existing ancestor):
    ``pathconf(PC_NAME_MAX)``, 255 where the system does not tell."""
    return _limit(directory, "PC_NAME_MAX", FALLBACK_NAME_MAX)


def path_max(directory: PathLike) -> int:
    """The longest path [bytes, its terminating NUL included] the system takes for a file in
    ``directory``: ``pathconf(PC_PATH_MAX)``, 4096 where the system does not tell."""
    return _limit(directory, "PC_PATH_MAX", FALLBACK_PATH_MAX)


def temporary_name(target: Path) -> str:
    """The pattern of the temporary file of ``target``: ``.NAME.`` + 8 random characters +
    ``.part``, NAME cut (in bytes, as the file system counts) so that the whole is at most
    :func:`name_max` bytes. Returns the prefix given to :func:`tempfile.mkstemp`.

    Examples
    --------
    >>> len(temporary_name(Path("/tmp") / ("a" * 250))) + TEMPORARY_EXTRA - 2 <= 255
    True
    >>> temporary_name(Path("/tmp/r.h5"))
    '.r.h5.'
    """
    room = name_max(target.parent) - TEMPORARY_EXTRA
    name = os.fsencode(target.name)
    # a cut inside a multi-byte character is still a valid name: the raw bytes are kept
    return f".{os.fsdecode(name[: max(room, 1)])}."


def path_problem(target: PathLike) -> str | None:
    """Why ``target`` cannot be written as a file on this system, in a few words, or ``None``.

    A name (of the file or of a directory to create) longer than :func:`name_max` bytes, or a
    path whose temporary file (:func:`temporary_beside`, an absolute path) would be longer than
    :func:`path_max` allows.

    Examples
    --------
    >>> path_problem("out/r.h5") is None
    True
    >>> path_problem("x" * 300 + ".h5")
    'its name is 303 bytes, longer than the 255 the file system allows'
    """
    path = Path(target)
    limit = name_max(path.parent)
    for part in path.parts:
        size = len(os.fsencode(part))
        if size > limit:
            what = "its name" if part == path.name else f"the name of its directory {part[:40]}..."
            return f"{what} is {size} bytes, longer than the {limit} the file system allows"
    directory = os.fsencode(os.path.abspath(path.parent))
    temporary = len(directory) + 1 + len(os.fsencode(temporary_name(path))) + TEMPORARY_EXTRA - 2
    limit = path_max(path.parent)
    if temporary >= limit:
        return f"the path is {temporary} bytes with its temporary file, longer than the {limit - 1} allowed"
    return None


def create_directories(directory: PathLike) -> list[Path]:
    """Create ``directory`` and its missing ancestors; return those this call created,
    outermost first (for :func:`remove_directories` when the write they were made for fails).

    Raises ``OSError``, having removed what it created.
    """
    missing: list[Path] = []
    here = Path(directory)
    while not os.path.lexists(here) and here.parent != here:
        missing.append(here)
        here = here.parent
    created: list[Path] = []
    try:
        for folder in reversed(missing):
            try:
                folder.mkdir()
            except FileExistsError:  # made meanwhile by another process
                continue
            created.append(folder)
    except OSError:
        remove_directories(created)
        raise
    return created


def remove_directories(created: list[Path]) -> None:
    """Remove the directories :func:`create_directories` made, innermost first, those still empty."""
    for folder in reversed(created):
        with contextlib.suppress(OSError):
            folder.rmdir()


def temporary_beside(target: Path) -> tuple[int, str]:
    """A new, empty temporary file in ``target``'s directory (created if missing), for ``target``.

    Returns the open descriptor and the name (``.NAME.XXXXXXXX.part``, NAME shortened so that
    the name fits :func:`name_max`: :func:`temporary_name`); the file has mode 0600 until
    :func:`file_mode` is given to it. Raises ``OSError``.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(prefix=temporary_name(target), suffix=".part", dir=target.parent)


def publish(temporary: PathLike, target: PathLike, mode: int | None = None) -> None:
    """Put a complete temporary file in place: give it ``mode`` (default :func:`file_mode`),
    flush it to the disk, rename it over ``target`` with the stop signals held, then flush the
    directory's entries (best effort). Raises ``OSError``; the caller removes the temporary file
    then."""
    os.chmod(temporary, file_mode() if mode is None else mode)
    fsync_path(temporary)
    with signals_held():
        os.replace(temporary, target)
    with contextlib.suppress(OSError):
        fsync_path(Path(target).parent)


def read_at_most(fd: int, limit: int) -> bytes:
    """The bytes of the open file ``fd`` from where it stands, at most ``limit + 1`` of them (so
    that a caller sees a file larger than ``limit``), read in pieces of 1 MiB. Raises ``OSError``.

    Examples
    --------
    >>> import os
    >>> r, w = os.pipe(); _ = os.write(w, b"abcdef"); os.close(w)
    >>> read_at_most(r, 3)
    b'abcd'
    """
    chunks = []
    size = 0
    while size <= limit:
        chunk = os.read(fd, min(1 << 20, limit + 1 - size))
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks)


def write_atomically(path: PathLike, data: bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` whole or not at all (see the module's notes); returns the path.
    The file gets ``mode`` (default :func:`file_mode`) before it takes the name.

    Raises ``OSError`` (a full disk: :func:`is_no_space`), the target untouched and no
    temporary file (nor a directory made for it) left.

    Examples
    --------
    >>> import tempfile, pathlib, stat
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "deep" / "r.bin"
    >>> write_atomically(target, b"done") == target, target.read_bytes()
    (True, b'done')
    >>> stat.S_IMODE(target.stat().st_mode) == file_mode()
    True
    """
    target = Path(path)
    created = create_directories(target.parent)
    try:
        fd, tmp = temporary_beside(target)
    except BaseException:
        remove_directories(created)
        raise
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        publish(tmp, target, mode)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        remove_directories(created)
        raise
    return target


__all__ = [
    "FALLBACK_NAME_MAX",
    "FALLBACK_PATH_MAX",
    "NO_SPACE_ERRNOS",
    "NO_SPACE_TEXTS",
    "STOP_SIGNALS",
    "TEMPORARY_EXTRA",
    "create_directories",
    "current_umask",
    "file_mode",
    "fsync_path",
    "handlers_installed",
    "is_no_space",
    "name_max",
    "path_max",
    "path_problem",
    "publish",
    "read_at_most",
    "remove_directories",
    "same_file",
    "signals_held",
    "temporary_beside",
    "temporary_name",
    "write_atomically",
]
