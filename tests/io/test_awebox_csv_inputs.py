"""Malformed awebox exports (io/awebox_csv.py): each defect one ``InputError`` naming the place.

Synthetic exports in awebox's column scheme (``x_q{node}{parent}_{k}``, ``theta_diam_t_0``,
``outputs_tether_aero_{model}_{upper|lower}{node}_{k}``, ``outputs_aerodynamics_*{kite}_0``;
see tests/io/test_awebox_csv.py for the real export), written with csv directly. The expected
messages are the forms of ``InputError`` (``FILE: column C, row R: what``, rows counted as in
a spreadsheet, the header being row 1); the expected arrays follow from the columns written.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from input_files import write_export
from numpy.testing import assert_allclose

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io.awebox_csv import read_awebox_csv


def single_kite(rows: int = 3) -> dict[str, list[str]]:
    """Node 1 (the kite) on a 100 m main tether from the ground node 0, at rest."""
    cols: dict[str, list[str]] = {"time": [str(float(i)) for i in range(rows)]}
    for k, q in enumerate((60.0, 0.0, 80.0)):
        cols[f"x_q10_{k}"] = [str(q)] * rows
        cols[f"x_dq10_{k}"] = ["0.0"] * rows
    cols["theta_diam_t_0"] = ["0.004"]
    return cols


def read(tmp_path: Path, cols: dict[str, list[str]], name: str = "export.csv"):
    path = tmp_path / name
    write_export(path, cols)
    return read_awebox_csv(path)


def test_the_single_kite_reads(tmp_path: Path) -> None:
    traj = read(tmp_path, single_kite())
    assert [(s.node, s.parent, s.kind, s.diameter) for s in traj.segments] == [(1, 0, "main", 0.004)]


def test_a_field_beyond_the_csv_limit_is_not_csv(tmp_path: Path) -> None:
    # Python's csv module refuses a field longer than csv.field_size_limit() (131072 by default).
    limit = csv.field_size_limit()
    path = tmp_path / "export.csv"
    path.write_text("time,x\n0.0," + "1" * (limit + 1) + "\n")
    with pytest.raises(
        InputError, match=rf"not a readable CSV file \(field larger than field limit \({limit}\)\)$"
    ):
        read_awebox_csv(path)


@pytest.mark.parametrize(
    ("column", "row", "cell", "message"),
    [
        ("x_q10_2", 1, "inf", r"column x_q10_2, row 3: not finite: 'inf'$"),
        ("theta_diam_t_0", 0, "thick", r"column theta_diam_t_0, row 2: not a number: 'thick'$"),
        (
            "theta_diam_t_0",
            0,
            "-0.004",
            r"column theta_diam_t_0, row 2: must be a positive diameter, got -0.004$",
        ),
    ],
)
def test_a_bad_cell_is_named_with_its_row(
    tmp_path: Path, column: str, row: int, cell: str, message: str
) -> None:
    cols = single_kite()
    cols[column][row] = cell
    with pytest.raises(InputError, match=message):
        read(tmp_path, cols)


def test_no_node_positions(tmp_path: Path) -> None:
    with pytest.raises(
        InputError, match=r"column x_q\{node\}\{parent\}_0: missing: no node positions found$"
    ):
        read(tmp_path, {"time": ["0.0", "1.0"], "theta_diam_t_0": ["0.004"]})


def test_a_name_that_does_not_split_without_nodes_and_parents(tmp_path: Path) -> None:
    # "121" could be node 12 of parent 1 or node 1 of parent 21: awebox's nodes/parent say which.
    cols = single_kite()
    for k in range(3):
        cols[f"x_q121_{k}"] = ["1.0"] * 3
        cols[f"x_dq121_{k}"] = ["0.0"] * 3
    with pytest.raises(InputError, match=r"column x_q121_0: cannot split the name into node and parent"):
        read(tmp_path, cols)
    # nodes and parent columns of different lengths are no help either (they are ignored).
    cols["nodes"], cols["parent"] = ["1", "12"], ["0"]
    with pytest.raises(InputError, match=r"column x_q121_0: cannot split"):
        read(tmp_path, cols)
    # A nodes column that is not a list of node numbers is refused, naming its cell (it was
    # ignored before issue 26, as the nodes/parent columns of different lengths still are).
    cols["nodes"], cols["parent"] = ["1", "twelve"], ["0", "1"]
    with pytest.raises(InputError, match=r"column nodes, row 3: must be a node number .*, got 'twelve'$"):
        read(tmp_path, cols)


def test_a_parent_without_positions(tmp_path: Path) -> None:
    cols = single_kite()
    for k in range(3):
        cols[f"x_q32_{k}"] = ["1.0"] * 3
        cols[f"x_dq32_{k}"] = ["0.0"] * 3
    with pytest.raises(InputError, match=r"column x_q32_0: parent node 2 has no position columns$"):
        read(tmp_path, cols)


def test_a_zero_length_segment(tmp_path: Path) -> None:
    cols = single_kite()
    for k in range(3):
        cols[f"x_q10_{k}"][2] = "0.0"  # the kite on the ground node in the third data row
    with pytest.raises(InputError, match=r"column x_q10_0, row 4: zero-length segment$"):
        read(tmp_path, cols)


def test_awebox_outputs_need_both_nodes_and_three_components(tmp_path: Path) -> None:
    # 'multi' has upper and lower, three components each: read; 'split' lacks its lower node's
    # columns: skipped, as outputs the export does not hold whole.
    cols = single_kite()
    for k in range(3):
        cols[f"outputs_tether_aero_multi_upper1_{k}"] = [str(k + 1.0)] * 3
        cols[f"outputs_tether_aero_multi_lower1_{k}"] = [str(-k - 1.0)] * 3
        cols[f"outputs_tether_aero_split_upper1_{k}"] = ["1.0"] * 3
    traj = read(tmp_path, cols)
    assert set(traj.awebox_forces) == {("multi", 1)}
    assert_allclose(traj.awebox_forces[("multi", 1)]["upper"], np.tile([1.0, 2.0, 3.0], (3, 1)), rtol=0)


def test_a_companion_with_other_times(tmp_path: Path) -> None:
    export = tmp_path / "export.csv"
    write_export(export, single_kite())
    companion = tmp_path / "companion.csv"
    write_export(companion, {"time": ["0.0", "1.0", "2.5"]})
    with pytest.raises(InputError, match=r"companion\.csv: column time: does not match the times of"):
        read_awebox_csv(export, companion)


def _with_kite_aerodynamics(cols: dict[str, list[str]]) -> dict[str, list[str]]:
    prefix = "outputs_aerodynamics_"
    cols[f"{prefix}dyn_pressure1_0"] = ["500.0"] * 3
    cols[f"{prefix}alpha1_0"] = ["0.1"] * 3
    for k, (chord, span) in enumerate(((1.0, 0.0), (0.0, 1.0), (0.0, 0.0))):
        cols[f"{prefix}ehat_chord1_{k}"] = [str(chord)] * 3
        cols[f"{prefix}ehat_span1_{k}"] = [str(span)] * 3
    return cols


def test_kite_airspeed_from_the_air_velocity(tmp_path: Path) -> None:
    # Without an airspeed column, the airspeed is the norm of the air velocity: |(3, 4, 12)| = 13.
    cols = _with_kite_aerodynamics(single_kite())
    for k, v in enumerate((3.0, 4.0, 12.0)):
        cols[f"outputs_aerodynamics_air_velocity1_{k}"] = [str(v)] * 3
    traj = read(tmp_path, cols)
    assert_allclose(traj.kite_aerodynamics[1].airspeed, [13.0, 13.0, 13.0], rtol=1e-15)
    assert_allclose(traj.kite_aerodynamics[1].dynamic_pressure, [500.0] * 3, rtol=0)


def test_kite_aerodynamics_without_any_airspeed_are_left_out(tmp_path: Path) -> None:
    traj = read(tmp_path, _with_kite_aerodynamics(single_kite()))
    assert traj.kite_aerodynamics == {}
