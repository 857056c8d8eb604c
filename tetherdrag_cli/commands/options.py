"""What several commands share: the error type, JSON output, and the options spelled alike.

Each shared option is defined once here, so that it is spelled, typed and documented the same in
every command. Names of the extension points (split rules, quadrature rules, correlations) are
looked up in their registries when a value is checked or a command's help is shown, never
repeated here: a registered rule is an option value at once. The group's own ``--help`` needs
only click.
"""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import click

from ..errors import printable

#: The largest N_E a command accepts for one model evaluation.
MAX_ELEMENTS_OPTION = 1_000_000

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


class InputFailure(click.ClickException):
    """Bad input: one line on stderr, exit code 2.

    The message is shown through :func:`~tetherdrag_cli.errors.printable`: a file name or a
    value with a line break or a terminal escape in it stays one line of plain text.
    """

    exit_code = 2

    def format_message(self) -> str:
        from ..errors import printable

        return printable(self.message)


class FiniteFloatRange(click.FloatRange):
    """A float option that must be finite (``nan``, ``inf`` refused) and in a range.

    Every refusal is an :class:`InputFailure`: one line naming the option, exit code 2 (click's
    own range errors print the usage text around them). The help shows the range as
    ``click.FloatRange`` does.
    """

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        name = param.opts[0] if param is not None and param.opts else "value"
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InputFailure(f"{name}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise InputFailure(f"{name}: must be a finite number, got {value!r}")
        try:
            return super().convert(number, param, ctx)
        except click.BadParameter as exc:
            raise InputFailure(f"{name}: {exc.message}") from None


#: Reynolds numbers ``cd --range`` accepts: those of a case's C_D table (``[drag] points`` in
#: ``io.case.RANGES``; repeated so that ``--help`` needs no numpy, a test checks they agree).
REYNOLDS_RANGE = (1e-6, 1e12)
#: Step widths in log10(Re) ``cd --smoothing`` accepts: those of ``[drag] smoothing``.
SMOOTHING_RANGE = (1e-6, 10.0)
#: Figure widths [in] ``--plot-width`` accepts (``figures.convergence.MIN_WIDTH`` and up).
PLOT_WIDTH_RANGE = (3.0, 40.0)


#: The type of every input file argument: no check by click (whose "is a directory" is a usage
#: error of several lines); the readers refuse what is not a regular file, in one line.
INPUT_FILE = click.Path(dir_okay=True, file_okay=True)
INPUT_FILE.name = "file"  # shown as FILE in --help, as before


def handle_input_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn library input errors into :class:`InputFailure`."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from ..errors import FrameUndefinedError, InputError

        try:
            return func(*args, **kwargs)
        except InputError as exc:
            raise InputFailure(str(exc)) from None
        except FrameUndefinedError as exc:  # a case asks for the 'document' rule where it is undefined
            raise InputFailure(f"{exc}; choose another split rule (--rule)") from None

    return wrapper


def emit_json(payload: Any) -> None:
    """Write machine output on stdout: strict JSON, nothing else. Flushed at once, so that a
    stdout that cannot be written fails here, before the command's files are renamed into place
    (``commands/streams.py``), not at the interpreter's exit.

    A number that is undefined (NaN, an infinity: an error relative to a zero drag) is ``null``,
    wherever it is. Every string (a case name, a file name, a message) goes through the
    sanitiser (:func:`~tetherdrag_cli.errors.printable`), as on the terminal: a control
    character is the text of its escape (``"x\\x1b[2J"``), and a file name that is not UTF-8
    holds ``\\udcff`` as text, never a lone surrogate that a strict JSON reader refuses.
    """
    sys.stdout.write(json.dumps(_strict(payload), indent=2, allow_nan=False) + "\n")
    sys.stdout.flush()


def _strict(value: Any) -> Any:
    """``value`` (parsed-JSON-like: dicts, lists, scalars) with every string made printable and
    every non-finite float (a Python or numpy float) replaced by ``None``."""
    if isinstance(value, str):
        return printable(value)
    if isinstance(value, dict):
        return {_strict(k): _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_option(text: str = "Print JSON on stdout and nothing else.") -> Decorator:
    """``--json``: machine output on stdout, passed as ``as_json``."""
    return click.option("--json", "as_json", is_flag=True, help=text)


def elements_option(text: str) -> Decorator:
    """``--elements/-n N``: the N_E of one model evaluation, passed as ``elements``."""
    return click.option(
        "--elements",
        "-n",
        type=click.IntRange(1, MAX_ELEMENTS_OPTION),
        default=None,
        help=text,
    )


class SuggestingChoice(click.Choice):  # type: ignore[type-arg]
    """A ``click.Choice`` that answers a misspelt value with the closest choice (difflib)."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter as exc:
            from ..errors import did_you_mean

            hint = did_you_mean(str(value), [str(c) for c in self.choices])
            self.fail(exc.message.rstrip(".") + hint, param, ctx)


class LazyChoice(SuggestingChoice):
    """A :class:`SuggestingChoice` whose choices are looked up each time they are used (a
    registry's names): an entry registered after import is a choice, and nothing is imported
    for the choices until a command's help or a value needs them.

    Parameters
    ----------
    names : callable
        ``names() -> tuple of str``, the current choices.
    """

    def __init__(self, names: Callable[[], Sequence[str]]) -> None:
        self._names = names
        super().__init__(())

    @property  # type: ignore[override]
    def choices(self) -> tuple[str, ...]:
        return tuple(self._names())

    @choices.setter
    def choices(self, value: Any) -> None:  # click.Choice.__init__ sets them: they are looked up
        pass


def rule_names() -> tuple[str, ...]:
    """The split rules' names, from their registry (``physics.split.SPLIT_RULES``)."""
    from ..physics.split import SPLIT_RULES

    return tuple(SPLIT_RULES)


def quadrature_names() -> tuple[str, ...]:
    """The quadrature rules' names, from their registry (``physics.quadrature.QUADRATURES``)."""
    from ..physics.quadrature import QUADRATURES

    return tuple(QUADRATURES)


class RegistryOption(click.Option):
    """A ``click.Option`` whose help ends with the names a registry holds when it is shown.

    ``names`` is called only when the help is rendered (``--help``, ``docs/cli.md``).
    """

    def __init__(self, *args: Any, names: Callable[[], Sequence[str]], text: str, **kwargs: Any) -> None:
        self._names, self._text = names, text
        super().__init__(*args, **kwargs)

    @property  # type: ignore[override]
    def help(self) -> str:
        return f"{self._text} One of {', '.join(self._names())}."

    @help.setter
    def help(self, value: Any) -> None:  # click.Option.__init__ sets it: it is composed on use
        pass


def _check_rule(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is not None and value not in (names := rule_names()):
        from ..errors import did_you_mean

        raise InputFailure(
            f"--rule: unknown split rule {value!r}; expected one of {', '.join(names)}"
            + did_you_mean(value, names)
        )
    return value


def rule_option(text: str) -> Decorator:
    """``--rule NAME``: a split rule by name, checked in one line, passed as ``rule``."""
    return click.option(
        "--rule",
        cls=RegistryOption,
        names=rule_names,
        text=text,
        metavar="NAME",
        default=None,
        callback=_check_rule,
    )


def reference_tolerance_option() -> Decorator:
    """``--reference-tolerance X``: the relative tolerance of the reference quadrature."""
    return click.option(
        "--reference-tolerance",
        type=FiniteFloatRange(1e-15, 1e-2),
        default=1e-13,
        show_default=True,
        help="Relative tolerance of the reference quadrature.",
    )


def tolerances_option(text: str, default: str | None = None) -> Decorator:
    """``--tolerance/-t TOL``: tolerances, repeatable or comma-separated, passed as ``tolerances``."""
    return click.option(
        "--tolerance",
        "-t",
        "tolerances",
        metavar="TOL",
        multiple=True,
        default=(default,) if default is not None else (),
        show_default=default is not None,
        help=text,
    )


def plot_option(text: str = "Write the figure (.png, .svg, .pdf).") -> Decorator:
    """``--plot FILE``: a figure file, its format from the suffix, passed as ``plot_path``.

    Checked by the command (:func:`tetherdrag_cli.io.outputs.check_output`), in one line."""
    return click.option("--plot", "plot_path", metavar="FILE", type=click.Path(), default=None, help=text)


def plot_dir_option(text: str) -> Decorator:
    """``--plot-dir DIR``: a folder for one figure per case or segment, passed as ``plot_dir``.

    Checked by the command (:func:`tetherdrag_cli.io.outputs.check_directory`), in one line."""
    return click.option("--plot-dir", "plot_dir", metavar="DIR", type=click.Path(), default=None, help=text)


def strict_option() -> Decorator:
    """``--strict``: a warning (implausible input, Re outside a correlation) is exit code 2."""
    return click.option(
        "--strict",
        is_flag=True,
        help="Treat warnings (implausible input, Reynolds numbers outside the correlation's "
        "range) as errors: the output is complete, the exit code is 2 (for CI).",
    )


def print_warnings(path: str, messages: list[str]) -> None:
    """Each warning on stderr, one line: ``warning: PATH: MESSAGE``."""
    if not messages:
        return
    from .console import make_console, say

    err = make_console(stderr=True)
    for message in messages:
        say(err, f"warning: {path}: {message}")


def exit_if_strict(strict: bool, n_warnings: int, code: int = 0) -> None:
    """End the command: exit code 2 under ``--strict`` when there was a warning, else ``code``."""
    if strict and n_warnings:
        from .console import make_console

        make_console(stderr=True).print(f"Error: --strict: {n_warnings} warning(s), exit code 2")
        click.get_current_context().exit(2)
    if code:
        click.get_current_context().exit(code)


#: Quantities a tolerance can apply to (repeated from ``studies.convergence.NEEDED_QUANTITIES``
#: so that ``--help`` needs no numpy; a test checks they agree).
QUANTITY_NAMES = ("total", "upper", "lower", "moment", "all")


def parse_sweep(text: str, option: str = "--sweep") -> list[int]:
    """``1,2,4,...`` or ``A..B`` (A, 2A, 4A, ... up to B), sorted and deduplicated.

    Raises :class:`InputFailure` naming ``option`` and quoting the value as typed.

    Examples
    --------
    >>> parse_sweep("1..16,3")
    [1, 2, 3, 4, 8, 16]
    """
    import re

    out: list[int] = []
    for raw in text.split(","):
        part = raw.strip()
        m = re.fullmatch(r"(\d+)\s*\.\.\s*(\d+)", part)
        try:
            if m:
                first, last = int(m.group(1)), int(m.group(2))
                if first < 1 or last < first:
                    raise ValueError
                values = [first * 2**k for k in range(64) if first * 2**k <= last]
            else:
                values = [int(part)]
                if values[0] < 1:
                    raise ValueError
        except ValueError:
            raise InputFailure(
                f"{option}: {raw!r} is not a positive integer or a range A..B (A <= B)"
            ) from None
        for v in values:
            if v > MAX_ELEMENTS_OPTION:
                raise InputFailure(
                    f"{option}: {raw!r} is out of range 1..{MAX_ELEMENTS_OPTION} (memory and time grow "
                    "with N_E); sweep fewer elements"
                )
        out.extend(values)
    return sorted(set(out))


def parse_tolerances(texts: tuple[str, ...] | list[str], default: tuple[float, ...]) -> list[float]:
    """Repeated and/or comma-separated tolerances, each finite and > 0 (``default`` if none).

    Examples
    --------
    >>> parse_tolerances(("1e-2,1e-3", "1e-6"), (1e-2,))
    [0.01, 0.001, 1e-06]
    """
    import math

    if not texts:
        return list(default)
    out: list[float] = []
    for text in texts:
        for raw in text.split(","):
            part = raw.strip()
            try:
                value = float(part)
            except ValueError:
                raise InputFailure(f"--tolerance: {raw!r} is not a number") from None
            if not (math.isfinite(value) and value > 0.0):
                raise InputFailure(f"--tolerance: {raw!r} must be a finite number > 0")
            if value not in out:
                out.append(value)
    return out


def sweep_option(text: str) -> Decorator:
    """``--sweep/-s LIST``: an N_E sweep (``1,2,4`` or ``A..B``), passed as ``sweep`` (a string)."""
    return click.option("--sweep", "-s", "sweep", metavar="LIST", default=None, help=text)


def _check_quantity(ctx: click.Context, param: click.Parameter, value: str) -> str:
    if value not in QUANTITY_NAMES:
        raise InputFailure(f"--quantity: {value!r} is not one of {', '.join(QUANTITY_NAMES)}")
    return value


def quantity_option(text: str) -> Decorator:
    """``--quantity total|upper|lower|moment|all``: what a tolerance applies to, as ``quantity``."""
    return click.option(
        "--quantity",
        metavar="|".join(QUANTITY_NAMES),
        default="all",
        show_default=True,
        callback=_check_quantity,
        help=text,
    )


def _check_quadratures(
    ctx: click.Context, param: click.Parameter, value: str | None
) -> tuple[str, ...] | None:
    if value is None:
        return None
    names = tuple(n.strip() for n in value.split(",") if n.strip())
    many = getattr(param, "_tetherdrag_many", False)
    if not names or (len(names) > 1 and not many):
        expected = "a rule or a comma-separated list of rules" if many else "one rule"
        raise InputFailure(f"--quadrature: expected {expected}, got {value!r}")
    known = quadrature_names()
    for name in names:
        if name not in known:
            raise InputFailure(
                f"--quadrature: unknown quadrature rule {name!r}; expected one of {', '.join(known)}"
            )
    if len(set(names)) != len(names):
        raise InputFailure(f"--quadrature: a rule is named twice in {value!r}")
    return names


def quadrature_option(text: str, many: bool = False, short: bool = True) -> Decorator:
    """``--quadrature/-q NAME[,NAME...]``: quadrature rules of 'multi', passed as ``quadrature``.

    A tuple of names (one unless ``many``), or ``None`` when absent (the case's
    ``[models] quadrature``). ``short=False`` leaves out ``-q`` where a command already uses it.
    """
    flags = ("--quadrature", "-q") if short else ("--quadrature",)

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        decorated = click.option(
            *flags,
            "quadrature",
            cls=RegistryOption,
            names=quadrature_names,
            text=text,
            metavar="NAME[,NAME...]" if many else "NAME",
            default=None,
            callback=_check_quadratures,
        )(func)
        for p in getattr(decorated, "__click_params__", []):
            if p.name == "quadrature":
                p._tetherdrag_many = many  # type: ignore[attr-defined]
        return decorated

    return decorate


def case_inputs(option: str, cases: Any) -> list[tuple[str, str]]:
    """The inputs a command read through its cases, as ``refuse_aliases`` takes them: each
    case file (named by ``option``) and the files it refers to (a ``[wind] file``)."""
    out: list[tuple[str, str]] = []
    for case in cases:
        out.append((option, case.path))
        out += [(f"[wind] file of {case.path}", f) for f in getattr(case, "files", ())]
    return out
