"""Terminal output: one rich console for tables on stdout, one for messages on stderr.

Set ``TETHERDRAG_PLAIN=1`` (the tests do) for deterministic output: no colour, no terminal
detection, a fixed width of 120 columns.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Mapping
from typing import Any

#: Columns of the output that is not a terminal (a file, a pipe), and its lines (rich's default).
FILE_WIDTH, FILE_HEIGHT = 120, 25
#: The smallest and largest width [columns] on a terminal: ``COLUMNS`` or the terminal's size
#: within them. Narrower, rich leaves a table's cells empty (``COLUMNS=5``: not one number; 0:
#: nothing printed at all); wider is of no use and ``COLUMNS=99999999`` would pad lines to it.
TERMINAL_WIDTHS = (80, 1000)
#: The same for the lines (``LINES``), which the progress bar of ``batch`` reads.
TERMINAL_HEIGHTS = (10, 1000)


def _plain() -> bool:
    return os.environ.get("TETHERDRAG_PLAIN", "") not in ("", "0")


def _within(value: int, bounds: tuple[int, int]) -> int:
    return min(max(value, bounds[0]), bounds[1])


def terminal_size(stream: Any, environ: Mapping[str, str] = os.environ) -> tuple[int, int]:
    """The columns and lines of the terminal ``stream`` writes to: ``COLUMNS`` and ``LINES`` (of
    ``environ``) where they are positive integers, else the terminal's own size (80 x 25 where
    it reports none), within :data:`TERMINAL_WIDTHS` and :data:`TERMINAL_HEIGHTS`.

    Examples
    --------
    >>> import io
    >>> terminal_size(io.StringIO(), {"COLUMNS": "0", "LINES": "abc"})
    (80, 25)
    >>> terminal_size(io.StringIO(), {"COLUMNS": "99999999", "LINES": "-5"})
    (1000, 25)
    >>> terminal_size(io.StringIO(), {"COLUMNS": "132"})
    (132, 25)
    """
    try:
        columns, lines = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError):  # not a terminal, or no file descriptor
        columns, lines = 0, 0
    sizes = []
    for variable, measured, default in (("COLUMNS", columns, 80), ("LINES", lines, FILE_HEIGHT)):
        given = environ.get(variable, "").strip()
        value = int(given) if given.isdigit() and len(given) <= 9 else 0
        sizes.append(value or measured or default)
    return _within(sizes[0], TERMINAL_WIDTHS), _within(sizes[1], TERMINAL_HEIGHTS)


def make_console(stderr: bool = False) -> Any:
    """A rich console on stdout (tables) or stderr (messages, progress): :data:`FILE_WIDTH`
    columns unless the stream is a terminal (then :func:`terminal_size`)."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    if _plain():
        return Console(file=stream, width=FILE_WIDTH, no_color=True, color_system=None, force_terminal=False)
    width, height = terminal_size(stream) if stream.isatty() else (FILE_WIDTH, FILE_HEIGHT)
    return Console(file=stream, width=width, height=height, highlight=False)


def lazy_console(stderr: bool = False) -> Callable[[], Any]:
    """A function giving :func:`make_console`'s console, made at its first call (the same one
    afterwards): a command that may print nothing (``batch --quiet``) then never imports rich,
    20 to 30 ms of its start."""
    made: list[Any] = []

    def console() -> Any:
        if not made:
            made.append(make_console(stderr))
        return made[0]

    return console


def stderr_is_terminal() -> bool:
    """Whether progress bars may be drawn."""
    return not _plain() and sys.stderr.isatty()
