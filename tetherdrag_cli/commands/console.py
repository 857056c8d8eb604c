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
from collections.abc import Callable, Iterable
from typing import Any

from ..errors import printable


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


def make_console(stderr: bool = False) -> Any:
    """A rich console on stdout (tables) or stderr (messages, progress), showing every string
    as text (see the module's docstring)."""
    console_class = _console_class()
    stream = sys.stderr if stderr else sys.stdout
    if _plain():
        return console_class(file=stream, width=120, no_color=True, color_system=None, force_terminal=False)
    width = None if stream.isatty() else 120
    return console_class(file=stream, width=width)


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
