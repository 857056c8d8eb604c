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
from .commands.options import RULE_NAMES

__all__ = ["COMMANDS", "RULE_NAMES", "cli", "main"]


def main() -> None:
    """Entry point of the console script.

    When the command is done the process ends at once (``os._exit`` after flushing stdout and
    stderr): every file is closed by then, and the interpreter's own teardown of numba, LLVM
    and HDF5 took 0.2 to 0.3 s of a 2 s ``batch`` run. Not while coverage.py measures, which
    saves its data at exit.
    """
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
