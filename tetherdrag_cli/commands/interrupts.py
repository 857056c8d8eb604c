"""Ctrl-C and kill: every command stops at once, writes nothing, says so, and exits 130 or 143.

:func:`interruptible` wraps a command's function: while it runs, SIGINT and SIGTERM raise
:class:`Interrupted` (a ``KeyboardInterrupt``, so every ``finally`` and every atomic writer of
:mod:`tetherdrag_cli.io.outputs` cleans up on the way out); the wrapper then prints
"interrupted: nothing written to FILE" (or "interrupted" when the command was to write
nothing) on stderr and exits ``128 + signal``: 130 for SIGINT, 143 for SIGTERM (129 for SIGHUP,
a closed terminal).

The files a command was to write are read from its parameters by name
(:data:`OUTPUT_PARAMETERS`); a command with other names can list them with ``outputs=``.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from ..system.files import handlers_installed

#: Parameters of the commands that name files or folders they write.
OUTPUT_PARAMETERS = ("out", "junit", "csv_path", "plot_path", "plot_dir", "example")
#: The signals that stop a command (SIGHUP: the terminal was closed; exit code 129).
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived (SIGINT, SIGTERM or SIGHUP); ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


#: The stop signals caught while :func:`signals_raise` is active, oldest first: for code that
#: calls a library which swallows the exception a handler raises inside its own calls (CasADi).
_caught: list[int] = []


def _raise(signum: int, frame: Any) -> None:
    _caught.append(signum)
    raise Interrupted(signum)


def raise_if_interrupted() -> None:
    """Raise :class:`Interrupted` if a stop signal arrived while :func:`signals_raise` was
    active, even when the exception its handler raised was lost inside a library's call.

    A loop that calls such a library (CasADi) calls this between steps.
    """
    if _caught:
        raise Interrupted(_caught[0])


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """While the block runs, SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` in the main thread.

    Outside the main thread (where Python cannot set handlers) the handlers are left alone.
    The previous handlers are restored at the end.
    """
    numbers = [getattr(signal, name) for name in STOP_SIGNALS if hasattr(signal, name)]
    _caught.clear()
    try:
        with handlers_installed(dict.fromkeys(numbers, _raise)):
            yield
    finally:
        _caught.clear()


def interrupted_message(outputs: Sequence[str]) -> str:
    """The line printed on an interrupt.

    Examples
    --------
    >>> interrupted_message(["conv.png", "conv.csv"])
    'interrupted: nothing written to conv.png, conv.csv'
    >>> interrupted_message([])
    'interrupted'
    """
    from ..errors import printable

    return printable(f"interrupted: nothing written to {', '.join(outputs)}") if outputs else "interrupted"


def exit_interrupted(exc: BaseException, outputs: Sequence[str]) -> None:
    """Print the message of ``exc`` (an interrupt) and exit with ``128 + signal``."""
    signum = getattr(exc, "signum", signal.SIGINT)
    with contextlib.suppress(Exception):
        sys.stderr.write(interrupted_message(outputs) + "\n")
        sys.stderr.flush()
    raise SystemExit(128 + int(signum))


def interruptible(
    func: Callable[..., Any] | None = None, *, outputs: Sequence[str] = OUTPUT_PARAMETERS
) -> Any:
    """Decorate a command's function: SIGINT and SIGTERM stop it cleanly (see the module).

    ``outputs`` names the parameters that hold files or folders the command writes.
    """

    def decorate(function: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(function)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            planned = [str(kwargs[name]) for name in outputs if kwargs.get(name)]
            try:
                with signals_raise():
                    return function(*args, **kwargs)
            except KeyboardInterrupt as exc:
                exit_interrupted(exc, planned)

        return wrapper

    return decorate(func) if func is not None else decorate


__all__ = [
    "OUTPUT_PARAMETERS",
    "Interrupted",
    "exit_interrupted",
    "interrupted_message",
    "interruptible",
    "raise_if_interrupted",
    "signals_raise",
]
