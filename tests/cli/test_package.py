"""Package-level gates: the public API resolves, the version has one source, the changelog
follows Keep a Changelog and names that version."""

from __future__ import annotations

import re
import tomllib

import pytest
from conftest import ROOT

import tetherdrag_cli as td


@pytest.mark.parametrize("name", sorted(td._API))
def test_public_api_names_resolve(name: str) -> None:
    obj = getattr(td, name)
    assert obj is not None
    assert obj.__doc__, f"{name} has no docstring"


def test_dir_lists_the_public_api() -> None:
    # Tab completion in a notebook finds the API, and only the API.
    assert dir(td) == sorted(["__version__", *td._API])


def test_unknown_attribute() -> None:
    with pytest.raises(AttributeError):
        td.no_such_name  # noqa: B018


def test_version_single_source() -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert td.__version__ == pyproject["project"]["version"]


def test_version_is_the_installed_distribution() -> None:
    # __version__ is a constant (no importlib.metadata at start-up): it must be the version
    # pip installed, or a stale install would report another version than its metadata.
    from importlib import metadata

    assert td.__version__ == metadata.version("tetherdrag")


def test_changelog_names_the_version() -> None:
    text = (ROOT / "CHANGELOG.md").read_text()
    assert "[Keep a Changelog]" in text
    versions = re.findall(r"^## \[([^\]]+)\]", text, re.M)
    assert versions[0] == "Unreleased"
    assert td.__version__ in versions, "CHANGELOG.md has no section for the package version"
