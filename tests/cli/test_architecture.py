"""The layers of docs/architecture.md hold, and the gate that enforces them (``lint-imports``,
run by ``make lint``) fails on an import against the flow and on a circle."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"

pytestmark = pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter is a test extra")

LAYERS = ("system", "physics", "io", "studies", "figures", "commands")


def _lint(tree: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"],
        cwd=tree,
        env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )


def _copy(tmp_path: Path) -> Path:
    tree = tmp_path / "tree"
    shutil.copytree(
        ROOT / "tetherdrag_cli", tree / "tetherdrag_cli", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copy(ROOT / "pyproject.toml", tree / "pyproject.toml")
    return tree


def test_every_layer_is_a_package_of_the_tree() -> None:
    for layer in LAYERS:
        assert (ROOT / "tetherdrag_cli" / layer / "__init__.py").is_file(), layer
    top = {p.name for p in (ROOT / "tetherdrag_cli").glob("*.py")}
    assert top == {"__init__.py", "__main__.py", "api.py", "cli.py", "errors.py"}


def test_the_tree_keeps_its_contracts(tmp_path: Path) -> None:
    result = _lint(_copy(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize(
    ("module", "line", "broken"),
    [
        # physics importing a study: against the flow.
        ("physics/segment.py", "from ..studies import checks as _bad\n", "Layers"),
        # the system layer importing physics: against the flow.
        ("system/files.py", "from ..physics import segment as _bad\n", "Layers"),
        # io importing a figure: against the flow.
        ("io/case.py", "from ..figures import convergence as _bad\n", "Layers"),
        # a kernel importing the API module.
        ("physics/split.py", "from .. import api as _bad\n", "never imports"),
        # a circle inside a layer: laws <- environment, and now laws -> environment.
        ("physics/laws.py", "from . import environment as _bad\n", "No circle"),
        # a file format written outside io: CSV by a command, XML by a study, HDF5 by a figure.
        ("commands/convergence.py", "import csv as _bad\n", "format libraries"),
        ("studies/validation.py", "import xml.etree.ElementTree as _bad\n", "format libraries"),
        ("figures/trajectory.py", "import h5py as _bad\n", "format libraries"),
        # a study calling the JUnit writer itself instead of handing its report to the command.
        ("studies/validation.py", "from ..io import junit as _bad\n", "writers of their output files"),
    ],
)
def test_an_import_against_the_flow_fails(tmp_path: Path, module: str, line: str, broken: str) -> None:
    tree = _copy(tmp_path)
    path = tree / "tetherdrag_cli" / module
    text = path.read_text()
    # after `from __future__ import annotations`, so that the file still compiles
    head, sep, rest = text.partition("from __future__ import annotations\n")
    path.write_text(head + sep + line + rest)
    result = _lint(tree)
    assert result.returncode != 0
    verdicts = [ln for ln in result.stdout.splitlines() if ln.endswith((" KEPT", " BROKEN"))]
    # The contract named is broken (an import upwards also closes a circle, so others may be too).
    assert any(broken in ln and ln.endswith(" BROKEN") for ln in verdicts), verdicts
