"""The ``tetherdrag`` command group: each command lives in its own module, imported on use."""

from __future__ import annotations

from importlib import import_module
from typing import IO, Any

import click

from .. import __version__
from ..errors import did_you_mean, printable

#: The commands, as ``name: "module:function"`` below ``tetherdrag_cli.commands``; loaded on use.
COMMANDS = {
    "evaluate": "evaluate:evaluate",
    "cd": "cd:cd",
    "batch": "batch:batch",
    "convergence": "convergence:convergence",
    "check": "check:check",
    "validate": "validate:validate",
    "trajectory": "trajectory:trajectory",
    "export": "export:export",
    "shape": "shape:shape",
}


class OneLineUsageError(click.UsageError):
    """A usage error shown on one line, with a hint to ``--help``, instead of click's block of three
    (usage, hint, error): bad input on the command line reads like bad input in a file."""

    def __init__(self, error: click.UsageError) -> None:
        super().__init__(error.format_message(), error.ctx)

    def show(self, file: IO[Any] | None = None) -> None:
        hint = f" (see '{self.ctx.command_path} --help')" if self.ctx is not None else ""
        # click's messages may hold line breaks (joined), and a file name or value an escape
        message = printable(" ".join(self.format_message().split()))
        click.echo(f"Error: {message}{hint}", file=file, err=file is None)


class LazyGroup(click.Group):
    """A group whose commands live in their own modules, imported when used or listed.

    A misspelt command name gets a suggestion (``tetherdrag evalute``: did you mean
    'evaluate'?), and every usage error, of the group or of a command, is one line. An
    interrupt that a command does not handle itself (SIGINT, or SIGXCPU: the CPU time limit)
    is one line and ``128 + signal`` too (:mod:`~tetherdrag_cli.commands.interrupts`).
    """

    def make_context(
        self, info_name: str | None, args: list[str], parent: click.Context | None = None, **extra: Any
    ) -> click.Context:
        try:
            return super().make_context(info_name, args, parent, **extra)
        except click.UsageError as exc:
            raise _one_line(exc) from None

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            raise _one_line(exc) from None
        except KeyboardInterrupt as exc:  # a command without its own handling (click: "Aborted!", 1)
            from .interrupts import exit_interrupted

            exit_interrupted(exc, [])

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        name = args[0] if args else ""
        if name and not name.startswith("-") and name not in COMMANDS:
            ctx.fail(f"no such command {name!r}{did_you_mean(name, COMMANDS)}")
        return super().resolve_command(ctx, args)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module, name = COMMANDS[cmd_name].split(":")
        command = getattr(import_module(f".{module}", __package__), name)
        assert isinstance(command, click.Command)
        return command


@click.group(
    cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100}
)
@click.version_option(__version__, "--version", prog_name="tetherdrag")
def cli() -> None:
    """Validate tether drag models of airborne wind energy.

    Evaluates the 'split', 'single' and 'multi' models of the note "Tether drag in the awebox"
    (Leuthold et al., 2020) against a high-accuracy quadrature of the continuous drag integral.

    \b
    Example:
      tetherdrag evaluate cases/crosswind-main-tether.toml
      tetherdrag evaluate cases/*.toml --elements 40 --json
    """


def _one_line(error: click.UsageError) -> click.UsageError:
    # A bare ``tetherdrag`` shows the help (click's NoArgsIsHelpError): left as it is.
    if isinstance(error, OneLineUsageError | click.exceptions.NoArgsIsHelpError):
        return error
    return OneLineUsageError(error)
