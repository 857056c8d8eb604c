"""The ``tetherdrag`` command line: a thin layer over the Python API.

Commands (:mod:`tetherdrag_cli.commands`) parse their options, call one library function, and
format the result. Library errors (:class:`~tetherdrag_cli.errors.InputError`) become one line on
stderr and exit code 2. Heavy modules (numpy, scipy, rich) are imported inside the commands so
that ``--help`` is fast.
"""

from __future__ import annotations

import os
import sys

from .commands.group import COMMANDS, cli

__all__ = ["COMMANDS", "cli", "main"]


#: glibc's ``mallopt`` parameters (malloc.h) and the values set by :func:`keep_freed_memory`.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest
TRIM_THRESHOLD_BYTES = 512 << 20


def keep_freed_memory() -> bool:
    """Make glibc's malloc serve blocks up to 32 MiB from its heap and keep what is freed.

    By default a block above 128 KiB (a chunk of results, a deflated HDF5 chunk) is mapped
    fresh and unmapped when freed, so every chunk of a run touches new pages: on a virtual
    machine each first touch is a page fault the host serves (here 0.25 to 2.7 s a GB). With
    this the chunks reuse the memory of the chunks before. Returns whether it was set (not on
    a C library without ``mallopt``).
    """
    import ctypes

    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    ok = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
    return bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1 and ok)


#: Threads of OpenBLAS (numpy's BLAS) unless the user chose: one. No command does linear
#: algebra big enough to share out, and idle BLAS threads spun for 2 % of a ``batch`` run's CPU
#: time beside this tool's own threads and workers.
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "1")


def main() -> None:
    """Entry point of the console script.

    When the command is done the process ends at once (``os._exit`` after flushing stdout and
    stderr): every file is closed by then, and the interpreter's own teardown of numba, LLVM
    and HDF5 took 0.2 to 0.3 s of a 2 s ``batch`` run. Not while coverage.py measures, which
    saves its data at exit.
    """
    keep_freed_memory()
    os.environ.setdefault(*BLAS_THREADS)  # before numpy is imported (read when OpenBLAS loads)
    try:
        cli(prog_name="tetherdrag")
    except SystemExit as done:
        code = done.code
        if "coverage" in sys.modules or not (code is None or isinstance(code, int)):
            raise
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError):  # a closed pipe: exit as the interpreter's own exit would
            os._exit(code or 120)
        os._exit(code or 0)


if __name__ == "__main__":  # pragma: no cover
    main()
