"""What several commands share: the error type, JSON output, and the options spelled alike.

Each shared option is defined once here, so that it is spelled, typed and documented the same in
every command. Heavy modules are not imported: ``--help`` needs only click.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from typing import Any

import click

#: Split-rule names, repeated here so that ``--help`` needs no numpy (a test checks they agree).
RULE_NAMES = ("equivalent", "document", "lever", "half")

#: The largest N_E a command accepts for one model evaluation.
MAX_ELEMENTS_OPTION = 1_000_000

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


class InputFailure(click.ClickException):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = 2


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
    """Write machine output on stdout: strict JSON (no NaN), nothing else."""
    sys.stdout.write(json.dumps(payload, indent=2, allow_nan=False) + "\n")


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


def _check_rule(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is not None and value not in RULE_NAMES:
        raise InputFailure(f"--rule: unknown split rule {value!r}; expected one of {', '.join(RULE_NAMES)}")
    return value


def rule_option(text: str) -> Decorator:
    """``--rule NAME``: a split rule by name, checked in one line, passed as ``rule``."""
    return click.option(
        "--rule",
        metavar="NAME",
        default=None,
        callback=_check_rule,
        help=f"{text} One of {', '.join(RULE_NAMES)}.",
    )


def reference_tolerance_option() -> Decorator:
    """``--reference-tolerance X``: the relative tolerance of the reference quadrature."""
    return click.option(
        "--reference-tolerance",
        type=click.FloatRange(1e-15, 1e-2),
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
    """``--plot FILE``: a figure file, its format from the suffix, passed as ``plot_path``."""
    return click.option(
        "--plot", "plot_path", metavar="FILE", type=click.Path(dir_okay=False), default=None, help=text
    )


def plot_dir_option(text: str) -> Decorator:
    """``--plot-dir DIR``: a folder for one figure per case or segment, passed as ``plot_dir``."""
    return click.option(
        "--plot-dir", "plot_dir", metavar="DIR", type=click.Path(file_okay=False), default=None, help=text
    )


#: Quadrature-rule names, repeated here so that ``--help`` needs no numpy (a test checks they agree).
QUADRATURE_NAMES = ("midpoint", "trapezoid", "gauss", "graded")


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
    for name in names:
        if name not in QUADRATURE_NAMES:
            raise InputFailure(
                f"--quadrature: unknown quadrature rule {name!r}; expected one of {', '.join(QUADRATURE_NAMES)}"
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
            metavar="NAME[,NAME...]" if many else "NAME",
            default=None,
            callback=_check_quadratures,
            help=f"{text} One of {', '.join(QUADRATURE_NAMES)}.",
        )(func)
        for p in getattr(decorated, "__click_params__", []):
            if p.name == "quadrature":
                p._tetherdrag_many = many  # type: ignore[attr-defined]
        return decorated

    return decorate
