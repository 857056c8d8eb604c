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
        self.source = source
        self.key = key
        self.message = message
        where = f"{source}: {key}: " if key else f"{source}: "
        super().__init__(where + message)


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
