"""Reading awebox ``write_to_csv`` exports: the shipped real export and synthetic ones."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from input_files import dual_kite, write_export
from numpy.testing import assert_allclose, assert_array_equal

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io.awebox_csv import read_awebox_csv

DATA = ROOT / "tests" / "data"
EXPORT = DATA / "awebox-single-kite.csv"
COMPANION = DATA / "awebox-single-kite-tether-drag.csv"
PROVENANCE = json.loads((DATA / "awebox-single-kite.csv.json").read_text())


def test_real_export_architecture_and_diameter() -> None:
    traj = read_awebox_csv(EXPORT, COMPANION)
    # Provenance file: architecture {1: 0}, one kite, diam_t optimised to 0.004434046801883646 m,
    # 400 rows from t = 0 to the period 6.553665299353633 s.
    assert [(s.node, s.parent, s.kind) for s in traj.segments] == [(1, 0, "main")]
    assert traj.segments[0].diameter == PROVENANCE["optimised_parameters_si"]["diam_t"]
    assert len(traj.time) == PROVENANCE["csv"]["rows"] == 400
    assert traj.time[0] == 0.0 and traj.time[-1] == pytest.approx(PROVENANCE["csv"]["period_s"], rel=1e-15)
    # The provenance's example row, read back exactly.
    row = PROVENANCE["example_row"]
    i = row["row_index"]
    assert traj.time[i] == row["time"]
    assert_array_equal(traj.positions[1][i], row["q10"])
    assert_array_equal(traj.velocities[1][i], row["dq10"])
    assert np.all(traj.positions[0] == 0) and np.all(traj.velocities[0] == 0)
    # awebox's outputs: in the export and in the companion file.
    assert {("multi", 1), ("split", 1)} <= set(traj.awebox_forces)
    assert traj.awebox_forces[("multi", 1)]["upper"].shape == (400, 3)


def test_synthetic_dual_kite_round_trip(tmp_path: Path, rng: np.random.Generator) -> None:
    cols, truth = dual_kite(rng)
    path = tmp_path / "dual.csv"
    write_export(path, cols)
    traj = read_awebox_csv(path)
    assert [(s.name, s.kind, s.diameter) for s in traj.segments] == [
        ("10", "main", 0.006),
        ("21", "secondary", 0.003),
        ("31", "secondary", 0.003),
    ]
    for node, (q, dq) in truth.items():
        assert_array_equal(traj.positions[node], q)  # repr() round-trips float64 exactly
        assert_array_equal(traj.velocities[node], dq)
    states = traj.states(traj.segments[1])
    assert_allclose(states.axis, truth[2][0] - truth[1][0], rtol=0, atol=0)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c.pop("x_dq21_1"), "column x_dq21_1: missing"),
        (lambda c: c.pop("time"), "column time: missing"),
        (lambda c: c["x_q31_2"].__setitem__(4, "abc"), "column x_q31_2, row 6: not a number: 'abc'"),
        (lambda c: c["x_q10_0"].__setitem__(2, ""), "column x_q10_0, row 4: empty cell"),
        (lambda c: c["time"].__setitem__(5, "0.1"), "column time, row 7: time not increasing"),
        (lambda c: c.pop("theta_diam_s_0"), "column theta_diam_s_0: missing"),
        (
            lambda c: c.__setitem__("theta_diam_t_0", ["-1"]),
            "column theta_diam_t_0, row 2: must be a positive",
        ),
    ],
)
def test_bad_exports(tmp_path: Path, rng: np.random.Generator, edit, message: str) -> None:
    cols, _ = dual_kite(rng)
    edit(cols)
    path = tmp_path / "bad.csv"
    write_export(path, cols)
    with pytest.raises(InputError) as info:
        read_awebox_csv(path)
    assert str(path) in str(info.value) and message in str(info.value)


def test_empty_and_missing(tmp_path: Path) -> None:
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputError, match="file is empty"):
        read_awebox_csv(empty)
    header_only = tmp_path / "header.csv"
    header_only.write_text("time,x_q10_0\n")
    with pytest.raises(InputError, match="no data rows"):
        read_awebox_csv(header_only)
    with pytest.raises(InputError, match="file not found"):
        read_awebox_csv(tmp_path / "nope.csv")
