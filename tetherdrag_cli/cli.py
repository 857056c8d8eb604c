"""The ``tetherdrag`` command line: a thin layer over the Python API.

Commands (:mod:`tetherdrag_cli.commands`) parse their options, call one library function, and
format the result. Library errors (:class:`~tetherdrag_cli.errors.InputError`) become one line on
stderr and exit code 2. Heavy modules (numpy, scipy, rich) are imported inside the commands so
that ``--help`` is fast.

:func:`main` is also the one place where what the process meets from outside its inputs ends
in one line and an exit code (:func:`failure_of`): a stdout that cannot be written
(:mod:`~tetherdrag_cli.commands.streams`), memory, open files and threads beyond the limits
(``ulimit -v``, ``-n``, ``-u``), the CPU time limit (``ulimit -t``:
:func:`~tetherdrag_cli.commands.interrupts.watch_cpu_limit`), any other ``OSError``. It also
sets the process up for its limits and environment (:func:`prepare_process`).
"""

from __future__ import annotations

import errno
import os
import re
import signal
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .commands.group import COMMANDS, cli

__all__ = ["COMMANDS", "cli", "main"]


def __getattr__(name: str) -> Any:
    # The command group is imported when asked for, not with this module: main() then catches
    # what importing click can raise under a small memory limit.
    if name in ("COMMANDS", "cli"):
        from .commands import group

        return getattr(group, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: glibc's ``mallopt`` parameters (malloc.h) and the values set by :func:`keep_freed_memory`.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD, M_ARENA_MAX = -1, -3, -8
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest
TRIM_THRESHOLD_BYTES = 512 << 20
#: Under an address-space limit (``ulimit -v``): one malloc arena for all threads (glibc reserves
#: 64 MiB of address space for each thread's own, 8 threads: over 400 MiB of a 1e6-state
#: ``batch``'s 855 MiB), and thread stacks of this size instead of ``ulimit -s`` (8 MiB).
LIMITED_ARENAS = 1
LIMITED_THREAD_STACK_BYTES = 2 << 20

#: Exit codes (docs/outputs.md): 2 for bad input and an output that cannot be written (stdout
#: included), as click's usage errors; 3 for a resource limit of the process (memory, open
#: files, threads or processes); 128 + the signal for a signal, as a shell reports a process
#: it killed: 141 (SIGPIPE) for a closed pipe, said by no message, and 152 (SIGXCPU) for the
#: CPU time limit (``commands/interrupts.py``).
EXIT_BAD_OUTPUT = 2
EXIT_LIMIT = 3
EXIT_BROKEN_PIPE = 128 + 13

#: What a command may ask for less of, by the limit it reached, in the line that says so.
LIMIT_HINTS = {
    "memory": {
        "batch": "use a smaller --chunk-size or fewer --workers",
        "evaluate": "use fewer --elements",
        "check": "use fewer --elements",
        "convergence": "use a shorter --sweep",
        "trajectory": "use fewer --elements or a shorter --sweep",
    },
    "files": {"batch": "use fewer --workers"},
    "processes": {"batch": "use fewer --workers"},
}
#: The texts of a library that could not be mapped into memory (dlopen, numpy's import).
MAPPING_FAILURES = ("failed to map segment", "cannot allocate memory", "out of memory")
#: The longest message kept of an exception that is quoted.
QUOTED_CHARACTERS = 240


def keep_freed_memory() -> bool:
    """Make glibc's malloc serve blocks up to 32 MiB from its heap and keep what is freed.

    By default a block above 128 KiB (a chunk of results, a deflated HDF5 chunk) is mapped
    fresh and unmapped when freed, so every chunk of a run touches new pages: on a virtual
    machine each first touch is a page fault the host serves (here 0.25 to 2.7 s a GB). With
    this the chunks reuse the memory of the chunks before. Under an address-space limit
    (``ulimit -v``), threads share :data:`LIMITED_ARENAS` arena(s) and have smaller stacks
    (:data:`LIMITED_THREAD_STACK_BYTES`): a 1e6-state ``batch`` then runs under 400 MiB.
    Returns whether it was set (not on a C library without ``mallopt``).
    """
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    ok = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
    if address_space_limit() is not None:
        import threading

        mallopt(M_ARENA_MAX, LIMITED_ARENAS)
        threading.stack_size(LIMITED_THREAD_STACK_BYTES)
    return bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1 and ok)


#: Threads of OpenBLAS (numpy's BLAS) unless the user chose: one. No command does linear
#: algebra big enough to share out, and idle BLAS threads spun for 2 % of a ``batch`` run's CPU
#: time beside this tool's own threads and workers.
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "1")
#: The matplotlib backend, whatever ``MPLBACKEND`` says: the tool only writes files, and an
#: unknown backend name made every command that draws end in a traceback.
MATPLOTLIB_BACKEND = ("MPLBACKEND", "agg")


def _limit(name: str) -> int | None:
    """The soft limit ``RLIMIT_<name>`` of the process, ``None`` when unlimited (or unknown)."""
    try:
        import resource

        soft = resource.getrlimit(getattr(resource, f"RLIMIT_{name}"))[0]
    except (ImportError, AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


def address_space_limit() -> int | None:
    """The address-space limit (``ulimit -v``) [bytes]; ``None`` when there is none."""
    return _limit("AS")


def prepare_process() -> None:
    """Set the process up for its environment and limits, before any command runs.

    The standard streams are guarded (:func:`~tetherdrag_cli.commands.streams.guard_streams`),
    SIGXFSZ is ignored (a write beyond ``ulimit -f`` fails with EFBIG, reported like a full
    disk, instead of killing the process), malloc is tuned (:func:`keep_freed_memory`),
    OpenBLAS runs one thread unless told otherwise, matplotlib draws with Agg, and under a CPU
    time limit SIGXCPU is handled.
    """
    from .commands.streams import guard_streams

    guard_streams()
    if hasattr(signal, "SIGXFSZ"):  # a file-size limit (ulimit -f): a write fails (EFBIG), said
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # as any failure to write, not a silent kill
    keep_freed_memory()
    os.environ.setdefault(*BLAS_THREADS)  # before numpy is imported (read when OpenBLAS loads)
    os.environ[MATPLOTLIB_BACKEND[0]] = MATPLOTLIB_BACKEND[1]
    if _limit("CPU") is not None:
        from .commands.interrupts import watch_cpu_limit

        watch_cpu_limit()


@dataclass(frozen=True)
class Failure:
    """How the process ends: ``line`` on stderr (none for a closed pipe) and ``code``."""

    line: str | None
    code: int


def _one_line(text: object) -> str:
    """``text`` on one line, at most :data:`QUOTED_CHARACTERS` long."""
    words = " ".join(str(text).split())
    return words if len(words) <= QUOTED_CHARACTERS else words[: QUOTED_CHARACTERS - 3] + "..."


def _mib(n_bytes: int) -> str:
    return f"{n_bytes / (1 << 20):,.0f} MiB"


def _command() -> str:
    """The command being run (its name on the command line), or ``""``."""
    try:
        from .commands.group import COMMANDS
    except Exception:  # noqa: BLE001 - what failed may be this import (out of memory)
        return ""
    return next((a for a in sys.argv[1:] if a in COMMANDS), "")


def _hint(limit: str, default: str) -> str:
    return LIMIT_HINTS[limit].get(_command(), default)


def _memory(exc: BaseException) -> Failure:
    """Out of memory, or a thread or a library that did not fit in the address space."""
    text = str(exc)
    limit = address_space_limit()
    size = re.search(r"allocate ([\d.]+ [KMGTPE]?i?B)", text)
    library = re.search(r"([\w.+-]+\.so[\w.]*)", text)
    if isinstance(exc, RuntimeError) and "thread" in text:
        what = "starting a thread"
    elif size:
        what = f"allocating {size.group(1)}"
    elif library:
        what = f"loading {library.group(1)}"
    else:
        what = _one_line(f"{type(exc).__name__}: {text}") if text else type(exc).__name__
    where = f"; the address-space limit (ulimit -v) is {_mib(limit)}" if limit is not None else ""
    # Only what a command computes grows with its options; libraries and threads need room.
    hint = f"{_hint('memory', 'ask for less')}, or raise the limit" if size else "raise the limit"
    if "llvm" in text:
        hint += ", or set TETHERDRAG_NO_NUMBA=1 (no compiled kernel)"
    return Failure(f"Error: out of memory ({what}{where}): {hint}", EXIT_LIMIT)


def _is_memory(exc: BaseException) -> bool:
    if isinstance(exc, MemoryError):
        return True
    if isinstance(exc, OSError) and exc.errno == errno.ENOMEM:
        return True
    text = str(exc).lower()
    if isinstance(exc, RuntimeError) and "can't start new thread" in text:
        return True
    if isinstance(exc, ImportError | OSError) and any(t in text for t in MAPPING_FAILURES):
        return True
    # Under an address-space limit, what fails to load (a library: ImportError, or llvmlite's
    # OSError without an errno) and the interpreter's own errors are most likely the limit. An
    # error of the program (ValueError...) is not: its traceback is a bug report.
    loading = isinstance(exc, ImportError | SystemError) or (isinstance(exc, OSError) and exc.errno is None)
    return address_space_limit() is not None and loading


def _os_failure(exc: OSError) -> Failure:
    """An ``OSError`` no layer below reported: open files, processes, or a file in one line."""
    if exc.errno in (errno.EMFILE, errno.ENFILE):
        limit = _limit("NOFILE")
        if exc.errno == errno.ENFILE:
            which = "the system's table of open files is full"
        else:
            which = "the open-file limit (ulimit -n)" + (
                f" is {limit}" if limit is not None else " is reached"
            )
        instead = _hint("files", "")
        return Failure(
            f"Error: too many open files: {which}; raise it{' or ' + instead if instead else ''}", EXIT_LIMIT
        )
    if exc.errno == errno.EAGAIN and isinstance(exc, BlockingIOError):
        limit = _limit("NPROC")
        which = f" (the process limit, ulimit -u, is {limit})" if limit is not None else ""
        instead = _hint("processes", "")
        return Failure(
            f"Error: cannot start a process or thread{which}: raise the limit{' or ' + instead if instead else ''}",
            EXIT_LIMIT,
        )
    where = f"{exc.filename}: " if exc.filename else ""
    reason = exc.strerror or _one_line(exc) or type(exc).__name__
    return Failure(_one_line(f"Error: {where}{reason}"), EXIT_BAD_OUTPUT)


def failure_of(exc: BaseException) -> Failure | None:
    """The line and exit code of an exception that reached the top, or ``None`` (a bug: its
    traceback is shown).

    Examples
    --------
    >>> failure_of(OSError(errno.EACCES, "Permission denied", "out/r.h5"))
    Failure(line='Error: out/r.h5: Permission denied', code=2)
    >>> failure_of(ZeroDivisionError("division by zero")) is None  # without ulimit -v
    True
    """
    from .commands.streams import StreamFailure
    from .errors import ResourceLimitError

    if isinstance(exc, StreamFailure):
        if exc.broken_pipe:  # the reader has gone (`| head`): quietly, as SIGPIPE would
            return Failure(None, EXIT_BROKEN_PIPE)
        reason = exc.error.strerror or _one_line(exc.error)
        return Failure(
            f"Error: {exc.name}: cannot write ({reason}); the output is incomplete", EXIT_BAD_OUTPUT
        )
    if isinstance(exc, KeyboardInterrupt):  # before or after a command's own handling
        from .commands.interrupts import interrupted_message

        signum = int(getattr(exc, "signum", 2))
        return Failure(interrupted_message([], signum), 128 + signum)
    if isinstance(exc, ResourceLimitError):
        return Failure(_one_line(f"Error: {exc}"), EXIT_LIMIT)
    if _is_memory(exc):
        return _memory(exc)
    if isinstance(exc, OSError):
        return _os_failure(exc)
    return None


def _end(code: int) -> None:
    """End the process with ``code``, at once (``os._exit`` after flushing stdout and stderr):
    every file is closed by then, and the interpreter's own teardown of numba, LLVM and HDF5
    took 0.2 to 0.3 s of a 2 s ``batch`` run. Not while coverage.py measures, which saves its
    data at exit."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - reported already, or nowhere to report it
            pass
    if "coverage" in sys.modules:
        raise SystemExit(code)
    os._exit(code)


def _run() -> int:
    """The command, to its exit code; a failure of the process said in one line."""
    try:
        prepare_process()
        from .commands.group import cli
        from .commands.streams import stream_failure

        try:
            cli(prog_name="tetherdrag")
        except SystemExit as done:
            if not (done.code is None or isinstance(done.code, int)):
                raise
            code = done.code or 0
        else:  # pragma: no cover - click's standalone mode always exits
            code = 0
        sys.stdout.flush()  # what is still buffered (JSON): its failure is the command's
        lost = stream_failure()  # a failure of stdout that a caller caught and went on
        if lost is not None:
            failure = failure_of(lost)
            assert failure is not None
            return _say(failure) if code == 0 else code
        return code
    except SystemExit:
        raise
    except BaseException as exc:
        try:
            failure = failure_of(exc)
        except MemoryError:  # too little memory even to import what describes it
            if not isinstance(exc, MemoryError):
                raise exc from None
            failure = Failure("Error: out of memory (starting the interpreter)", EXIT_LIMIT)
        if failure is None:
            raise
        return _say(failure)


def _say(failure: Failure) -> int:
    """Write the line of ``failure`` on stderr (if it can be written); its exit code."""
    if failure.line is not None:
        try:
            sys.stderr.write(failure.line + "\n")
        except Exception:  # noqa: BLE001 - stderr cannot be written either
            pass
    return failure.code


def main() -> None:
    """Entry point of the console script: run the command and end with its exit code."""
    _end(_run())


if __name__ == "__main__":  # pragma: no cover
    main()
