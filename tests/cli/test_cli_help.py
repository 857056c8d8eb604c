"""Every command has help with an example, and docs/cli.md is the commands' current help."""

from __future__ import annotations

import click
import pytest
from click.testing import CliRunner
from conftest import ROOT

from tetherdrag_cli.cli import COMMANDS, cli
from tetherdrag_cli.commands.clidoc import render


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_help_and_an_example(name: str) -> None:
    result = CliRunner().invoke(cli, [name, "--help"])
    assert result.exit_code == 0, result.output
    command = cli.get_command(click.Context(cli), name)
    assert command is not None and command.help and len(command.help.strip()) > 40
    assert "Example:" in result.output
    assert f"tetherdrag {name}" in result.output.split("Example:", 1)[1]


def test_group_help() -> None:
    result = CliRunner().invoke(cli, ["--help"])
    assert result.exit_code == 0
    for name in COMMANDS:
        assert name in result.output


def test_cli_reference_is_current() -> None:
    committed = (ROOT / "docs" / "cli.md").read_text()
    assert committed == render(), "docs/cli.md is out of date: run `make docs`"
