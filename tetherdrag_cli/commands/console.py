"""Terminal output: one rich console for tables on stdout, one for messages on stderr.

Set ``TETHERDRAG_PLAIN=1`` (the tests do) for deterministic output: no colour, no terminal
detection, a fixed width of 120 columns.

Every string printed comes from somewhere a user or a file chose (a case name, a file name, a
key, a CSV header), so the consoles made here are the one gate to the terminal:

- no rich markup, no emoji codes and no highlighting are interpreted: ``[/]`` or ``[bold]`` in a
  case name is shown as written (and never raises ``MarkupError``);
- every control or format character of every string (an escape ``\\x1b``, ``\\r``, a bell,
  ``\\u202e``, a lone surrogate from an undecodable file name) is shown as its escape text by
  :func:`~tetherdrag_cli.errors.printable`, before the layout (so tables keep their widths), and
  again on every segment rendered (for rich ``Text`` objects made elsewhere): rich's own
  colours are the only escapes that reach a terminal;
- line breaks are kept, as tables and captions have them; a string from a file goes into a
  title or a cell through :func:`shown`, which escapes its line breaks too, and a message is
  printed with :func:`say`, one line whatever it holds.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from ..errors import printable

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


def shown(text: str) -> str:
    """A string from a file or the command line, as a table cell, a title or a message quotes
    it: every control character escaped, line breaks included (one line stays one line)."""
    return printable(str(text))


_CONSOLE_CLASS: list[type] = []


def _console_class() -> type:
    """The rich ``Console`` that sanitises what it prints (made once, on first use)."""
    if _CONSOLE_CLASS:
        return _CONSOLE_CLASS[0]
    from rich.console import Console, RenderHook
    from rich.segment import Segment

    class _Escaped:
        """A renderable's segments with every control character of their text escaped."""

        def __init__(self, renderable: Any) -> None:
            self.renderable = renderable

        def __rich_console__(self, console: Any, options: Any) -> Iterable[Any]:
            for segment in console.render(self.renderable, options):
                text = segment.text
                if segment.control or text.isprintable() or not text:
                    yield segment
                else:
                    yield Segment(printable(text, newlines=True), segment.style, segment.control)

    class _EscapeHook(RenderHook):
        def process_renderables(self, renderables: list[Any]) -> list[Any]:
            return [_Escaped(r) for r in renderables]

    class SafeConsole(Console):  # type: ignore[misc]
        """A console that shows every string as text: no markup, no raw control characters."""

        def __init__(self, **kwargs: Any) -> None:
            super().__init__(markup=False, emoji=False, highlight=False, **kwargs)
            self.push_render_hook(_EscapeHook())

        def render_str(self, text: str, **kwargs: Any) -> Any:
            kwargs.update(markup=False, emoji=False)
            return super().render_str(printable(text, newlines=True), **kwargs)

    _CONSOLE_CLASS.append(SafeConsole)
    return SafeConsole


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
    """A rich console on stdout (tables) or stderr (messages, progress), showing every string
    as text (see the module's docstring): :data:`FILE_WIDTH` columns unless the stream is a
    terminal (then :func:`terminal_size`)."""
    console_class = _console_class()
    stream = sys.stderr if stderr else sys.stdout
    if _plain():
        return console_class(
            file=stream, width=FILE_WIDTH, no_color=True, color_system=None, force_terminal=False
        )
    width, height = terminal_size(stream) if stream.isatty() else (FILE_WIDTH, FILE_HEIGHT)
    return console_class(file=stream, width=width, height=height)


def say(console: Any, text: str) -> None:
    """Print ``text`` on ``console`` as one line: every control character escaped, line breaks
    included, never wrapped (a message: ``wrote FILE``, ``Error: ...``, ``warning: ...``)."""
    console.print(shown(text), soft_wrap=True)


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
