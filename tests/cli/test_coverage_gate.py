"""The per-module coverage gate of ``make test`` (tests/coverage_gate.py) can fail.

The figures are made up, so that the expected verdicts follow from the gate's two rules by
arithmetic: a module under 90 % fails however high the total, and a total under 95 % fails
with every module at 90 % or more.
"""

from __future__ import annotations

from pathlib import Path

import coverage_gate
import pytest
from conftest import ROOT


def test_a_module_at_94_percent_fails_a_total_above_95() -> None:
    # 94 of 100 lines in one module, 1000 of 1000 in another: total 1094 / 1100 = 99.45 %, but
    # 94 % >= 90 % passes; 89 of 100 (89 %) fails with the total still 1089 / 1100 = 99.0 %.
    counts = {"a.py": (100, list(range(6))), "b.py": (1000, [])}
    assert coverage_gate.failures(counts) == ([], pytest.approx(100 * 1094 / 1100))
    counts = {"a.py": (100, list(range(11))), "b.py": (1000, [])}
    assert coverage_gate.failures(counts) == (["a.py"], pytest.approx(100 * 1089 / 1100))


def test_the_total_fails_with_every_module_above_90() -> None:
    # 91 of 100 in each of two modules: 91 % each (passes), total 91 % < 95 % (fails in main).
    counts = {"a.py": (100, list(range(9))), "b.py": (100, list(range(9)))}
    low, total = coverage_gate.failures(counts)
    assert low == [] and total == pytest.approx(91.0) and total < coverage_gate.TOTAL_MINIMUM


def test_a_module_without_statements_counts_as_run() -> None:
    # An empty __init__.py has no statements: nothing can be left unrun.
    assert coverage_gate.percent(0, 0) == 100.0


def test_every_module_of_the_library_layers_is_gated() -> None:
    # The modules on disk under physics, io, studies (and system, where it exists), found here
    # independently by glob.
    on_disk = {
        p.relative_to(ROOT).as_posix()
        for layer in ("physics", "io", "studies", "system")
        for p in (ROOT / "tetherdrag_cli" / layer).rglob("*.py")
    }
    gated = set(coverage_gate.gated_modules())
    assert gated == on_disk - set(coverage_gate.EXCLUDED)
    assert all(reason for reason in coverage_gate.EXCLUDED.values())


def test_missing_data_is_a_failure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert coverage_gate.main([str(tmp_path / "none")]) == 1
    assert "no coverage data" in capsys.readouterr().out


def test_line_ranges() -> None:
    assert coverage_gate._line_ranges([7, 1, 2, 3, 9, 10]) == "1-3, 7, 9-10"
