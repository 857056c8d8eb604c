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


def temporary_beside(target: Path) -> tuple[int, str]:
    """A new, empty temporary file in ``target``'s directory (created if missing), for ``target``.

    Returns the open descriptor and the name (``.NAME.XXXXXXXX.part``); the file has mode 0600
    until :func:`file_mode` is given to it. Raises ``OSError``.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)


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


def write_atomically(path: PathLike, data: bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` whole or not at all (see the module's notes); returns the path.
    The file gets ``mode`` (default :func:`file_mode`) before it takes the name.

    Raises ``OSError`` (a full disk: :func:`is_no_space`), the target untouched and no
    temporary file left.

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
    fd, tmp = temporary_beside(target)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        publish(tmp, target, mode)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return target


__all__ = [
    "NO_SPACE_ERRNOS",
    "NO_SPACE_TEXTS",
    "STOP_SIGNALS",
    "current_umask",
    "file_mode",
    "fsync_path",
    "handlers_installed",
    "is_no_space",
    "publish",
    "same_file",
    "signals_held",
    "temporary_beside",
    "write_atomically",
]
