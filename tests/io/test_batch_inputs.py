"""`batch`'s inputs and results held to the rules of every other command (issue 12): a FIFO,
a directory or a bad template is one line with exit code 2, and no result leaves non-finite."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ROOT, run_process

CASE = str(ROOT / "cases" / "crosswind-main-tether.toml")


def batch(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``tetherdrag batch ARGS`` in a process of its own, numba off (these inputs never reach it)."""
    return run_process("batch", *args, cwd=cwd, timeout=120, env={"TETHERDRAG_NO_NUMBA": "1"})


def one_line(result: subprocess.CompletedProcess[str], *parts: str) -> None:
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    lines = [ln for ln in result.stderr.strip().splitlines() if not ln.startswith("warning:")]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    for part in parts:
        assert part in lines[0], lines[0]


def states_file(path: Path, upper_speed: float = 0.0, bad_row: int = 6, m: int = 10) -> Path:
    """A tether 100 m along x and 100 m up in a calm; row ``bad_row``'s kite moves at ``upper_speed``."""
    dq_upper = np.zeros((m, 3))
    dq_upper[bad_row, 0] = upper_speed
    with h5py.File(path, "w") as f:
        f["states/q_upper"] = np.tile([100.0, 0.0, 100.0], (m, 1))
        f["states/q_lower"] = np.zeros((m, 3))
        f["states/dq_upper"] = dq_upper
        f["states/dq_lower"] = np.zeros((m, 3))
    return path


def test_a_fifo_as_the_state_file_is_one_line_and_does_not_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "states.h5"
    os.mkfifo(fifo)
    one_line(batch(str(fifo), "--case", CASE, "--out", "r.h5", cwd=tmp_path), "not a regular file")
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("which", ["states", "case", "out"])
def test_a_directory_is_one_line(tmp_path: Path, which: str) -> None:
    states = states_file(tmp_path / "s.h5")
    args = {"states": str(states), "case": CASE, "out": str(tmp_path / "r.h5")}
    args[which] = str(tmp_path)
    result = batch(args["states"], "--case", args["case"], "--out", args["out"], cwd=tmp_path)
    one_line(result, str(tmp_path), "directory")


def test_a_non_finite_result_names_its_row_and_writes_nothing(tmp_path: Path) -> None:
    # A kite speed of 1e160 m/s is finite in the file, but its square overflows a double, so
    # the drag of row 6 would be infinite: since issue 26 the row is refused before it is
    # computed (beyond the float64 bound of plausibility.MAX_REPRESENTABLE), no result file left.
    states = states_file(tmp_path / "s.h5", upper_speed=1e160, bad_row=6)
    result = batch(str(states), "--case", CASE, "--out", "r.h5", cwd=tmp_path)
    one_line(result, "s.h5", "/states/dq_upper row 6", "beyond 1e+12 in magnitude")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]


def test_the_same_file_without_the_bad_row_runs(tmp_path: Path) -> None:
    # The control of the test above: the same states at rest give finite forces, exit 0.
    states = states_file(tmp_path / "s.h5", upper_speed=0.0)
    result = batch(str(states), "--case", CASE, "--out", "r.h5", "--quiet", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    with h5py.File(tmp_path / "r.h5") as f:
        assert np.isfinite(f["results/multi/total"][()]).all()


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("row", [0, 5, 9])
def test_the_result_check_finds_every_non_finite_value(value: float, row: int) -> None:
    # require_finite first sums each array (finite only if every value is) and only then
    # looks value by value: the first bad row of the first bad array is named, whatever the
    # value, as the value-by-value rule (np.isfinite) says.
    from tetherdrag_cli.errors import InputError
    from tetherdrag_cli.physics.finite import require_finite

    good = np.arange(30.0).reshape(10, 3)
    bad = good.copy()
    bad[row, 2] = value
    bad[7, 0] = np.nan  # a second one, later (or earlier) than ``row``
    first = min(row, 7)
    with pytest.raises(InputError) as caught:
        require_finite("s.h5", {"a": good, "b": bad}, row_offset=100, unit="row")
    assert "s.h5: b: non-finite result" in str(caught.value)
    assert f"in row {100 + first} (the first of {2 if row != 7 else 1})" in str(caught.value)
    # Finite values whose sum overflows: no error (the sum alone would have said "look").
    require_finite("s.h5", {"big": np.full((4, 3), 1.5e308)})
