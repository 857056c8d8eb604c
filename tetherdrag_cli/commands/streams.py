"""The standard streams of the command line: a write to stdout that fails ends the command in one line.

:func:`guard_streams` (called once by :func:`tetherdrag_cli.cli.main`) puts a
:class:`GuardedStream` in front of ``sys.stdout`` and ``sys.stderr``, so that every writer
(click, rich, ``print``, the JSON of ``--json``) goes through it:

- **stdout**: a write or flush that fails (``> /dev/full``: ENOSPC, a closed ``>&-``: EBADF, a
  pipe whose reader has gone: EPIPE, EIO) raises :class:`StreamFailure` in the command, which
  unwinds it like any error (its files, written in a transaction, are not renamed into place);
  the top level (:mod:`tetherdrag_cli.cli`) turns it into one line and an exit code.
  Afterwards the stream drops what is written to it, and its file descriptor is pointed at
  ``/dev/null``, so that the interpreter's own flush at exit finds nothing to complain about
  (the "Exception ignored ... BrokenPipeError" of Python's "Note on SIGPIPE").
- **stderr**: a failure there cannot be reported anywhere, so it is dropped: the messages are
  lost and the exit code is the command's own.
- A stream that the process was started without (``>&-``: ``sys.stdout`` is ``None``) gets
  ``/dev/null`` as its file descriptor (so that no file the tool opens takes fd 1 or 2 and
  receives what a library prints) and is a stream whose first write fails with EBADF.
- Text the stream's encoding cannot hold (``PYTHONIOENCODING=ascii``, ``LC_ALL=C`` without
  UTF-8 mode) is written with backslash escapes (``\\u03b5``) instead of failing.
- An unbuffered stdout (``PYTHONUNBUFFERED``) gets a buffer, flushed after each write: Python's
  own dropped the rest of a short write (``ulimit -f``) and the command exited 0.
"""

from __future__ import annotations

import errno
import io
import os
import sys
from typing import Any

#: The file descriptors of stdin, stdout and stderr.
STANDARD_FDS = (0, 1, 2)


class StreamFailure(Exception):
    """A write to a standard stream failed.

    Parameters
    ----------
    name : str
        ``"stdout"`` or ``"stderr"``.
    error : OSError
        The failure (its ``errno``: ENOSPC, EBADF, EPIPE, EIO...).
    """

    def __init__(self, name: str, error: OSError) -> None:
        self.name = name
        self.error = error
        super().__init__(f"{name}: {error.strerror or error}")

    @property
    def broken_pipe(self) -> bool:
        """Whether the stream was a pipe whose reader had gone (EPIPE)."""
        return isinstance(self.error, BrokenPipeError) or self.error.errno == errno.EPIPE


class GuardedStream:
    """A standard stream (text, or its binary ``buffer``) whose failures are :class:`StreamFailure`.

    Every attribute but ``write``, ``writelines``, ``flush`` and ``buffer`` is the stream's own.

    Parameters
    ----------
    stream : file object
        The stream written to.
    name : str
        ``"stdout"`` or ``"stderr"``, for the message.
    fatal : bool
        Raise on the first failure (stdout), or drop what cannot be written (stderr).
    closed_error : OSError, optional
        The stream was closed when the process started: the first write that is not empty
        fails with this error.
    flush_each : bool
        Flush after each write (the stream was unbuffered).
    """

    def __init__(
        self,
        stream: Any,
        name: str,
        fatal: bool,
        closed_error: OSError | None = None,
        flush_each: bool = False,
    ) -> None:
        self._stream = stream
        self._flush_each = flush_each
        self._name = name
        self._fatal = fatal
        self._closed_error = closed_error
        self._dead = False
        self._buffer: GuardedStream | None = None
        self._parent: GuardedStream | None = None
        #: The first failure of a fatal stream, kept: a caller may have caught it (click tries
        #: ``write("")`` inside ``except Exception``), and the top level still reports it.
        self.failure: StreamFailure | None = None

    def _fail(self, error: OSError) -> None:
        owner = self._parent or self
        already = owner._dead
        owner._abandon()
        if owner._fatal and not already:
            owner.failure = StreamFailure(owner._name, error)
            raise owner.failure from None

    def _abandon(self) -> None:
        """Drop everything written from now on; point the descriptor at /dev/null."""
        self._dead = True
        if self._buffer is not None:
            self._buffer._dead = True
        try:
            fd = self._stream.fileno()
            null = os.open(os.devnull, os.O_WRONLY)
        except (OSError, ValueError, AttributeError):
            return
        try:
            os.dup2(null, fd)
        except OSError:
            pass
        finally:
            os.close(null)

    @property
    def failed(self) -> bool:
        """Whether a write has failed (everything is dropped since)."""
        return (self._parent or self)._dead

    def write(self, data: Any) -> int:
        if self.failed:
            return len(data)
        if self._closed_error is not None and data:
            self._fail(self._closed_error)
            return len(data)
        try:
            written = int(self._stream.write(data))
            if self._flush_each:
                self._stream.flush()
            return written
        except OSError as exc:
            if data:  # an empty write loses nothing (/dev/full fails even that; click tries it)
                self._fail(exc)
            return len(data)

    def writelines(self, lines: Any) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        if self.failed:
            return
        try:
            self._stream.flush()
        except OSError as exc:
            self._fail(exc)

    @property
    def buffer(self) -> GuardedStream:
        """The binary stream beneath, guarded alike (click writes there when it re-encodes)."""
        if self._buffer is None:
            self._buffer = GuardedStream(self._stream.buffer, self._name, self._fatal, self._closed_error)
            self._buffer._parent = self
        return self._buffer

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)

    def __repr__(self) -> str:
        return f"<GuardedStream {self._name} of {self._stream!r}>"


def _reserve_standard_fds() -> set[int]:
    """Open ``/dev/null`` on each of fds 0, 1 and 2 the process was started without; return them."""
    missing = set()
    for fd in STANDARD_FDS:
        try:
            os.fstat(fd)
        except OSError:
            missing.add(fd)
    for fd in sorted(missing):
        null = os.open(os.devnull, os.O_RDONLY if fd == 0 else os.O_WRONLY)
        if null != fd:
            os.dup2(null, fd)
            os.close(null)
    return missing


def _prepared(stream: Any) -> tuple[Any, bool]:
    """``stream`` made ready to be guarded, and whether each write is to be flushed.

    What its encoding cannot hold is written as backslash escapes (not failing), as Python's
    stderr does (``surrogateescape``, the C locale's, fails on characters too). A stream
    without a buffer (``PYTHONUNBUFFERED``, ``python -u``) lost the rest of a short write (at
    ``ulimit -f``, on a full disk) without a word: it gets a buffer that writes everything or
    fails, flushed after each write as before.
    """
    if not isinstance(stream, io.TextIOWrapper):
        return stream, False
    errors = "backslashreplace" if stream.errors in ("strict", "surrogateescape") else stream.errors
    if isinstance(stream.buffer, io.RawIOBase):
        stream.flush()
        rebuilt = io.TextIOWrapper(
            io.BufferedWriter(stream.buffer),
            encoding=stream.encoding,
            errors=errors,
            line_buffering=stream.line_buffering,
            write_through=True,
        )
        return rebuilt, True
    try:
        stream.reconfigure(errors=errors)
    except (ValueError, OSError):  # pragma: no cover - a stream that cannot be reconfigured
        pass
    return stream, False


def _guard(stream: Any, fd: int, name: str, fatal: bool, missing: set[int]) -> Any:
    if isinstance(stream, GuardedStream):
        return stream
    if stream is None or fd in missing:
        closed = OSError(errno.EBADF, os.strerror(errno.EBADF))
        null = io.TextIOWrapper(io.FileIO(os.devnull, "w"), encoding="utf-8", errors="backslashreplace")
        return GuardedStream(null, name, fatal, closed_error=closed)
    prepared, flush_each = _prepared(stream)
    return GuardedStream(prepared, name, fatal, flush_each=flush_each)


def stream_failure() -> StreamFailure | None:
    """The first failure of the guarded stdout, if a write to it has failed."""
    return getattr(sys.stdout, "failure", None) if isinstance(sys.stdout, GuardedStream) else None


def guard_streams() -> None:
    """Put :class:`GuardedStream` in front of ``sys.stdout`` and ``sys.stderr`` (see the module)."""
    missing = _reserve_standard_fds()
    sys.stdout = _guard(sys.stdout, 1, "stdout", True, missing)
    sys.stderr = _guard(sys.stderr, 2, "stderr", False, missing)


__all__ = ["GuardedStream", "StreamFailure", "guard_streams", "stream_failure"]
