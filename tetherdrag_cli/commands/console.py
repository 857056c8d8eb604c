"""Terminal output: one rich console for tables on stdout, one for messages on stderr.

Set ``TETHERDRAG_PLAIN=1`` (the tests do) for deterministic output: no colour, no terminal
detection, a fixed width of 120 columns.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any


def _plain() -> bool:
    return os.environ.get("TETHERDRAG_PLAIN", "") not in ("", "0")


def make_console(stderr: bool = False) -> Any:
    """A rich console on stdout (tables) or stderr (messages, progress)."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    if _plain():
        return Console(file=stream, width=120, no_color=True, color_system=None, force_terminal=False)
    width = None if stream.isatty() else 120
    return Console(file=stream, width=width, highlight=False)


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
