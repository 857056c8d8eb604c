"""Every file the tool writes: checked before any work, then written whole or not at all.

One mechanism for every output (HDF5, JUnit XML, CSV, figures, exported functions); the
policy is in ``docs/outputs.md``, built on the primitives of :mod:`tetherdrag_cli.system.files`
(the same-file test, the full-disk test, signals held, the temporary file beside the target):

- :func:`refuse_aliases`: an output that is the same file as an input (the same path, a
  symbolic link to it, a hard link of it) or as another output is refused before anything is
  computed.
- :func:`check_output` and :func:`check_directory`: before anything is computed, an output
  must not be a directory (or, for a folder of figures, a file), must not be an existing
  non-regular file (``/dev/null``, a FIFO), must have a known suffix where the format comes from
  it, its names must fit the file system's limits (a name of at most ``NAME_MAX`` bytes, the
  temporary file's path within ``PATH_MAX``: :func:`~tetherdrag_cli.system.files.path_problem`),
  and its nearest existing ancestor must be a directory this process may write into. Missing
  parent directories are created when the file is written, for every output alike.
- :class:`Transaction`, :func:`atomic_file`, :func:`atomic_path`: each file is written to a
  temporary file created by :func:`tempfile.mkstemp` in the target's directory (an
  unpredictable name, created exclusively, so a pre-planted symbolic link is never followed),
  flushed and fsynced, given the mode ``0o666 & ~umask`` (0644 under the usual umask), and
  renamed over the target by :func:`os.replace` only when every file of the transaction is
  complete. On any exception (a KeyboardInterrupt included) the temporary files (and the
  directories made for them) are removed and the targets are untouched.
- A full disk (``ENOSPC``, ``EFBIG``, ``EDQUOT``) is :class:`OutputError` "no space left
  writing X"; any other failure to write is "cannot write X (reason)".

No click, no printing: the commands turn :class:`OutputError` (an
:class:`~tetherdrag_cli.errors.InputError`) into one line with exit code 2.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any, TypeAlias

from ..errors import InputError, printable
from ..system.files import (
    create_directories,
    current_umask,
    file_mode,
    fsync_path,
    is_no_space,
    path_problem,
    remove_directories,
    same_file,
    signals_held,
    temporary_beside,
)

#: A path, or a pair ``(option, path)`` naming where it came from (``("--out", "r.h5")``).
PathLike: TypeAlias = "str | os.PathLike[str]"
Named: TypeAlias = "str | os.PathLike[str] | tuple[str, str | os.PathLike[str] | None] | None"

#: Suffixes of the figure formats (matplotlib's names).
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


class OutputError(InputError):
    """An output that cannot or must not be written: one line, exit code 2 (the characters of
    a file's name that are not printable escaped: :func:`printable`).

    Parameters
    ----------
    path : str
        The output file.
    option : str
        The option that named it (``--out``), or empty.
    message : str
        What is wrong, naming the file.

    Examples
    --------
    >>> str(OutputError("r.h5", "--out", "no space left writing r.h5"))
    '--out: no space left writing r.h5'
    """

    def __init__(self, path: str, option: str, message: str) -> None:
        self.source = path
        self.key = option
        self.message = printable(message)
        Exception.__init__(self, f"{option}: {self.message}" if option else self.message)


def _named(item: Named, default: str = "") -> tuple[str, Path] | None:
    if item is None:
        return None
    if isinstance(item, tuple):
        label, path = item
        return None if path is None else (label, Path(path))
    return default, Path(item)


def refuse_aliases(outputs: Iterable[Named], inputs: Iterable[Named]) -> None:
    """Refuse any output that is the same file as an input, or as another output.

    Parameters
    ----------
    outputs, inputs : iterable of path or (option, path)
        The files to write and the files read; ``None`` entries (an option not given) are
        skipped. The option names the output in the message.

    Raises
    ------
    OutputError
        Naming the output, its option and the file it would destroy.
    """
    outs = [n for n in (_named(o) for o in outputs) if n is not None]
    ins = [n for n in (_named(i, "the input") for i in inputs) if n is not None]
    for k, (label, path) in enumerate(outs):
        for what, source in ins:
            if same_file(path, source):
                where = f"{what} {source}" if what == "the input" else f"the input {source} ({what})"
                raise OutputError(
                    str(path), label, f"{path} is the same file as {where}; refusing to overwrite it"
                )
        for other_label, other in outs[:k]:
            if same_file(path, other):
                also = f" ({other_label})" if other_label else ""
                raise OutputError(
                    str(path), label, f"{path} and {other}{also} are the same file; give distinct outputs"
                )


def _nearest_existing(path: Path) -> Path:
    here = path
    while not here.exists() and not here.is_symlink():
        if here.parent == here:
            break
        here = here.parent
    return here


def _check_length(path: Path, option: str) -> None:
    problem = path_problem(path)
    if problem is not None:
        raise OutputError(str(path), option, f"cannot write {path}: {problem}")


def _check_writable_parent(path: Path, option: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    ancestor = _nearest_existing(parent)
    if ancestor.is_symlink() and not ancestor.exists():
        raise OutputError(str(path), option, f"cannot write {path}: {ancestor} is a dangling link")
    if not ancestor.is_dir():
        raise OutputError(str(path), option, f"cannot write {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(str(path), option, f"cannot write {path}: directory {ancestor} is not writable")


def check_output(path: PathLike, option: str = "", figure: bool = False) -> Path:
    """Check, before any work, that ``path`` can be written as a file.

    Parameters
    ----------
    path : path
        The output file.
    option : str
        The option that named it, for the message.
    figure : bool
        Whether ``path`` is a figure, whose format comes from its suffix (:data:`FIGURE_SUFFIXES`).

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        An unknown suffix, a directory, an existing file that is not a regular file, or a
        parent that is not a writable directory.
    """
    p = Path(path)
    _check_length(p, option)
    if figure and p.suffix.lower() not in FIGURE_SUFFIXES:
        raise OutputError(
            str(p), option, f"{p}: unknown plot format {p.suffix or '(no suffix)'!r}; use .png, .svg or .pdf"
        )
    if p.is_dir():
        raise OutputError(str(p), option, f"cannot write {p}: is a directory")
    if p.exists() and not p.is_file():
        raise OutputError(str(p), option, f"cannot write {p}: exists and is not a regular file")
    _check_writable_parent(p, option)
    return p


def check_directory(path: PathLike, option: str = "") -> Path:
    """Check, before any work, that ``path`` is (or can be created as) a writable directory.

    Raises
    ------
    OutputError
        When it exists and is not a directory, or cannot be created or written into.
    """
    p = Path(path)
    _check_length(p, option)
    if p.exists():
        if not p.is_dir():
            raise OutputError(str(p), option, f"cannot write into {p}: exists and is not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputError(str(p), option, f"cannot write into {p}: the directory is not writable")
        return p
    _check_writable_parent(p / "x", option)
    return p


def _write_error(exc: BaseException, path: Path, option: str) -> OutputError:
    if is_no_space(exc):
        return OutputError(str(path), option, f"no space left writing {path}; nothing written")
    reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc) or type(exc).__name__
    return OutputError(str(path), option, f"cannot write {path} ({reason}); nothing written")


class Transaction:
    """The files of one command, written to temporary files and renamed together at the end.

    Use as a context manager: leaving the block normally renames every completed file into
    place (signals held back meanwhile); leaving it by an exception removes every temporary
    file and touches no target.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> with Transaction() as tx:
    ...     with tx.file(folder / "a.csv", "w") as fh:
    ...         _ = fh.write("x\\n")
    >>> (folder / "a.csv").read_text(), sorted(p.name for p in folder.iterdir())
    ('x\\n', ['a.csv'])
    """

    def __init__(self) -> None:
        self._pending: list[tuple[str, Path]] = []
        self._temporaries: list[str] = []
        self._directories: list[Path] = []  # made for the files: removed again on failure
        self.written: list[Path] = []

    def __enter__(self) -> Transaction:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None, tb: Any) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()

    def _temporary(self, target: Path, option: str) -> tuple[int, str]:
        try:
            self._directories += create_directories(target.parent)
            fd, tmp = temporary_beside(target)
        except OSError as exc:
            raise _write_error(exc, target, option) from None
        self._temporaries.append(tmp)
        return fd, tmp

    def _finish(self, tmp: str, target: Path) -> None:
        os.chmod(tmp, file_mode())
        self._pending.append((tmp, target))

    @contextlib.contextmanager
    def file(
        self,
        path: PathLike,
        mode: str = "wb",
        option: str = "",
        encoding: str | None = None,
        newline: str | None = None,
    ) -> Iterator[IO[Any]]:
        """A file object on a new temporary file beside ``path`` (``mode`` 'w' or 'wb').

        The file is flushed, fsynced and closed at the end of the block, and renamed to
        ``path`` when the transaction commits.
        """
        target = Path(path)
        fd, tmp = self._temporary(target, option)
        try:
            with os.fdopen(fd, mode, encoding=encoding, newline=newline) as handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
            self._finish(tmp, target)
        except OutputError:
            raise
        except OSError as exc:
            raise _write_error(exc, target, option) from None

    @contextlib.contextmanager
    def path(self, path: PathLike, option: str = "") -> Iterator[Path]:
        """The path of a new, empty temporary file beside ``path``, for libraries that open files
        by name; fsynced after the block and renamed to ``path`` when the transaction commits.

        HDF5 writing by name onto a full disk crashes the process (SIGSEGV in h5py's clean-up):
        an HDF5 file small enough is better built in memory and written with :meth:`file`.
        """
        target = Path(path)
        fd, tmp = self._temporary(target, option)
        os.close(fd)
        try:
            yield Path(tmp)
            fsync_path(tmp)
            self._finish(tmp, target)
        except OutputError:
            raise
        except (OSError, RuntimeError) as exc:
            raise _write_error(exc, target, option) from None

    def commit(self) -> list[Path]:
        """Rename every completed temporary file to its target; return the targets."""
        with signals_held():
            try:
                for tmp, target in self._pending:
                    os.replace(tmp, target)
                    self._temporaries.remove(tmp)
                    self.written.append(target)
            except OSError as exc:
                self.discard()
                raise _write_error(exc, target, "") from None
            directories = {target.parent for _, target in self._pending}
            self._pending = []
            self._directories = []
        for directory in directories:  # the renames themselves reach the disk (best effort)
            with contextlib.suppress(OSError):
                fsync_path(directory)
        return list(self.written)

    def discard(self) -> None:
        """Remove every temporary file, and the directories made for them; no target is touched."""
        with signals_held():
            for tmp in self._temporaries:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            remove_directories(self._directories)
            self._temporaries = []
            self._pending = []
            self._directories = []


@contextlib.contextmanager
def atomic_file(
    path: PathLike,
    mode: str = "wb",
    option: str = "",
    encoding: str | None = None,
    newline: str | None = None,
) -> Iterator[IO[Any]]:
    """Write one file atomically: a :class:`Transaction` of one :meth:`Transaction.file`.

    Examples
    --------
    >>> import tempfile, pathlib, stat
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "deep" / "r.txt"
    >>> with atomic_file(target, "w") as fh:
    ...     _ = fh.write("done")
    >>> target.read_text(), oct(stat.S_IMODE(target.stat().st_mode)) == oct(0o666 & ~current_umask())
    ('done', True)
    """
    with Transaction() as tx, tx.file(path, mode, option, encoding, newline) as handle:
        yield handle


@contextlib.contextmanager
def atomic_path(path: PathLike, option: str = "") -> Iterator[Path]:
    """Write one file atomically by name: a :class:`Transaction` of one :meth:`Transaction.path`."""
    with Transaction() as tx, tx.path(path, option) as tmp:
        yield tmp


__all__ = [
    "FIGURE_SUFFIXES",
    "OutputError",
    "Transaction",
    "atomic_file",
    "atomic_path",
    "check_directory",
    "check_output",
    "current_umask",
    "refuse_aliases",
    "same_file",
]
