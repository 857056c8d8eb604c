"""The ``tetherdrag`` command line: a thin layer over the Python API.

Commands (:mod:`tetherdrag_cli.commands`) parse their options, call one library function, and
format the result. Library errors (:class:`~tetherdrag_cli.errors.InputError`) become one line on
stderr and exit code 2. Heavy modules (numpy, scipy, rich) are imported inside the commands so
that ``--help`` is fast.
"""

from __future__ import annotations

from .commands.group import COMMANDS, cli
from .commands.options import RULE_NAMES

__all__ = ["COMMANDS", "RULE_NAMES", "cli", "main"]


def main() -> None:
    """Entry point of the console script."""
    cli(prog_name="tetherdrag")


if __name__ == "__main__":  # pragma: no cover
    main()
