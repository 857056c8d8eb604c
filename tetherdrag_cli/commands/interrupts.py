"""Ctrl-C and kill: every command stops at once, writes nothing, says so, and exits 130 or 143.

:func:`interruptible` wraps a command's function: while it runs, SIGINT and SIGTERM raise
:class:`Interrupted` (a ``KeyboardInterrupt``, so every ``finally`` and every atomic writer of
:mod:`tetherdrag_cli.io.outputs` cleans up on the way out); the wrapper then prints
"interrupted: nothing written to FILE" (or "interrupted" when the command was to write
nothing) on stderr and exits ``128 + signal``: 130 for SIGINT, 143 for SIGTERM (129 for SIGHUP,
a closed terminal).

SIGXCPU, the CPU time limit (``ulimit -t``), is handled as SIGTERM is at that moment
(:func:`cpu_limit_reached`, installed for the whole process by :func:`watch_cpu_limit`): it
raises in a command wrapped here, sets ``batch``'s stop flag, and waits while files are being
renamed (``system.files.signals_held``); the line is then "CPU time limit reached (ulimit -t):
nothing written to FILE" and the exit code 152. As the kernel kills the process with SIGKILL
at the hard limit, and ``ulimit -t N`` sets both limits to ``N``, :func:`watch_cpu_limit`
lowers the soft limit to one second below the hard one: that second is for cleaning up.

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
#: What is said, instead of "interrupted", when a signal is a resource limit.
LIMIT_MESSAGES = {"SIGXCPU": "CPU time limit reached (ulimit -t)"}
#: Seconds of CPU time between the soft limit (SIGXCPU) and the hard one (SIGKILL), for cleaning up.
CPU_LIMIT_MARGIN = 1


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


def interrupted_message(outputs: Sequence[str], signum: int | None = None) -> str:
    """The line printed on an interrupt (by ``signum``, SIGINT if not given).

    Examples
    --------
    >>> interrupted_message(["conv.png", "conv.csv"])
    'interrupted: nothing written to conv.png, conv.csv'
    >>> interrupted_message([])
    'interrupted'
    >>> interrupted_message(["r.h5"], signal.SIGXCPU)
    'CPU time limit reached (ulimit -t): nothing written to r.h5'
    """
    from ..errors import printable

    name = signal.Signals(signum).name if signum is not None else "SIGINT"
    what = LIMIT_MESSAGES.get(name, "interrupted")
    return printable(f"{what}: nothing written to {', '.join(outputs)}") if outputs else what


def exit_interrupted(exc: BaseException, outputs: Sequence[str]) -> None:
    """Print the message of ``exc`` (an interrupt) and exit with ``128 + signal``."""
    signum = int(getattr(exc, "signum", signal.SIGINT))
    with contextlib.suppress(Exception):
        sys.stderr.write(interrupted_message(outputs, signum) + "\n")
        sys.stderr.flush()
    raise SystemExit(128 + signum)


def cpu_limit_reached(signum: int, frame: Any) -> None:
    """The handler of SIGXCPU: whatever SIGTERM's handler is now, called with SIGXCPU (see the
    module); without one (no command of this module's running), :class:`Interrupted` all the
    same, which the command group (or the top level) ends in the line and exit code 152."""
    handler = signal.getsignal(signal.SIGTERM)
    if callable(handler) and handler is not cpu_limit_reached:
        handler(signum, frame)
        return
    raise Interrupted(signum)


def watch_cpu_limit() -> bool:
    """Under a CPU time limit, handle SIGXCPU (:func:`cpu_limit_reached`) and keep
    :data:`CPU_LIMIT_MARGIN` seconds between the soft and the hard limit; returns whether there
    is a limit. Call it from the main thread, before the command."""
    if not hasattr(signal, "SIGXCPU"):  # pragma: no cover - not POSIX
        return False
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_CPU)
    if soft == resource.RLIM_INFINITY and hard == resource.RLIM_INFINITY:
        return False
    if hard != resource.RLIM_INFINITY and hard > CPU_LIMIT_MARGIN and soft > hard - CPU_LIMIT_MARGIN:
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_CPU, (hard - CPU_LIMIT_MARGIN, hard))
    signal.signal(signal.SIGXCPU, cpu_limit_reached)
    return True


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
    "cpu_limit_reached",
    "exit_interrupted",
    "interrupted_message",
    "interruptible",
    "raise_if_interrupted",
    "signals_raise",
    "watch_cpu_limit",
]
