"""The ``tetherdrag`` command group: each command lives in its own module, imported on use."""

from __future__ import annotations

from importlib import import_module

import click

from .. import __version__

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
}


class LazyGroup(click.Group):
    """A group whose commands live in their own modules, imported when used or listed."""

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
