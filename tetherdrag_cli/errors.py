"""Exception types of the library. The CLI turns them into one-line messages with exit code 2."""

from __future__ import annotations

from collections.abc import Iterable


class TetherDragError(Exception):
    """Base class of every error the library raises on purpose."""


class InputError(TetherDragError):
    """Bad user input: a case file, a state file, a parameter.

    Parameters
    ----------
    source : str
        The file (or other source) the input came from.
    key : str
        The offending key, e.g. ``"[wind] speed"``; empty when the whole source is at fault.
    message : str
        What is wrong, in a few words.

    Examples
    --------
    >>> str(InputError("cases/a.toml", "[wind] speed", "must be >= 0 (m/s), got -3"))
    'cases/a.toml: [wind] speed: must be >= 0 (m/s), got -3'
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        # Every part through the sanitiser, bounded: a message is one printable line wherever it
        # goes (a terminal, JSON, a JUnit report), whatever a file or a file name holds.
        self.source = printable(source)
        self.key = _bounded(printable(key), MAX_KEY_CHARS)
        self.message = _bounded(printable(message), MAX_MESSAGE_CHARS)
        where = f"{self.source}: {self.key}: " if key else f"{self.source}: "
        super().__init__(where + self.message)


#: The longest key and message an :class:`InputError` shows [characters]; the readers quote
#: an input's text through :func:`excerpt`, far shorter, and this bounds what they did not.
MAX_KEY_CHARS, MAX_MESSAGE_CHARS = 200, 2000


def _bounded(text: str, limit: int) -> str:
    return text if len(text) <= limit else f"{text[: limit - 3]}... ({len(text)} characters)"


class ResourceLimitError(TetherDragError):
    """A resource limit of the process (open files, memory, processes: ``ulimit``) is too small for
    what was asked, found before the work began. The CLI says it in one line, exit code 3."""


class FrameUndefinedError(TetherDragError):
    """The note's tether frame (section 2.1) is undefined: the tether is parallel to y."""


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'X'?"`` when ``word`` is close to one of ``candidates`` (difflib), else ``""``.

    Shared by the case files (unknown keys and tables, values of enumerated keys) and the
    command line (command names, choices), so that every misspelling is answered alike.

    Examples
    --------
    >>> did_you_mean("diamter", ["diameter", "upper", "lower"])
    "; did you mean 'diameter'?"
    >>> did_you_mean("cdd", ["cd", "ct", "model"])
    "; did you mean 'cd'?"
    >>> did_you_mean("zzz", ["cd", "ct"])
    ''
    """
    import difflib

    names = [str(c) for c in candidates]
    close = difflib.get_close_matches(word, names, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def printable(text: str, newlines: bool = False) -> str:
    """``text`` with every character that is not printable shown as its Python escape.

    The one sanitiser of every string that came from a file or the command line (a case name,
    a file name, a key, a CSV header, a dataset name) on its way to a terminal, a table, an
    error message, a figure or a report: terminal escapes (``\\x1b``), carriage returns, bells,
    line breaks (unless ``newlines``), other control and format characters (``\\u202e``, the
    right-to-left override) and lone surrogates (``\\udcff``, an undecodable byte of a file name)
    become the text of their escape, so nothing reaches a terminal raw and one line stays one
    line. Backslashes are kept as they are, so the function is idempotent.

    Examples
    --------
    >>> printable("x\\x1b[2Jcleared\\r\\nnext")
    'x\\\\x1b[2Jcleared\\\\r\\\\nnext'
    >>> printable("a\\nb", newlines=True), printable("plain text")
    ('a\\nb', 'plain text')
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or (newlines and c == "\n") else repr(c)[1:-1] for c in text)


#: The most characters of an input's text an error message quotes (:func:`excerpt`).
EXCERPT_CHARS = 40


def excerpt(text: str, limit: int = EXCERPT_CHARS) -> str:
    """A bounded, sanitised quotation of an input's text for an error message: ``'...'``.

    :func:`printable`, cut to ``limit`` characters (``...`` marks the cut), in single quotes.

    Examples
    --------
    >>> excerpt("1.0e3x"), excerpt("9" * 200, 10)
    ("'1.0e3x'", "'9999999...' (200 characters)")
    """
    shown = printable(text)
    if len(shown) <= limit:
        return f"'{shown}'"
    return f"'{shown[: limit - 3]}...' ({len(text)} characters)"
