"""Generate ``docs/cli.md`` from the commands' own help, so the reference cannot drift.

``python -m tetherdrag_cli.commands.clidoc > docs/cli.md`` (``make docs``) writes it; a test fails when
the committed file differs from what this prints.
"""

from __future__ import annotations

import click

from .group import COMMANDS, cli


def _help(command: click.Command, name: str) -> str:
    ctx = click.Context(
        command, info_name=name, terminal_width=100, max_content_width=100, help_option_names=["-h", "--help"]
    )
    return command.get_help(ctx)


def render() -> str:
    """The Markdown text of ``docs/cli.md``."""
    parts = [
        "# Command reference",
        "",
        "Generated from the commands' `--help` by `make docs` (`python -m tetherdrag_cli.commands.clidoc`);"
        " do not edit by hand.",
        "",
        "## tetherdrag",
        "",
        "```",
        _help(cli, "tetherdrag"),
        "```",
    ]
    group_ctx = click.Context(cli, info_name="tetherdrag")
    for name in sorted(COMMANDS):
        command = cli.get_command(group_ctx, name)
        assert command is not None
        parts += ["", f"## tetherdrag {name}", "", "```", _help(command, f"tetherdrag {name}"), "```"]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":  # pragma: no cover
    print(render(), end="")
