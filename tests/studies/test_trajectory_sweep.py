"""`trajectory --sweep`: the N_E needed per quantity, its figure, and the merged forces legend."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner
from conftest import CASES, ROOT

from tetherdrag_cli.cli import cli
from tetherdrag_cli.figures.trajectory import coinciding_models, forces_figure, sweep_figure
from tetherdrag_cli.io.awebox_csv import read_awebox_csv
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.studies.trajectory import analyse_trajectory

EXPORT = str(ROOT / "tests" / "data" / "awebox-single-kite.csv")
TEMPLATE = str(CASES / "awebox-single-kite.toml")


def test_sweep_figure_marks_the_answers() -> None:
    traj = read_awebox_csv(EXPORT)
    (a,) = analyse_trajectory(
        traj, load_case(TEMPLATE, require_segment=False), sweep=[1, 2, 4, 8], tolerances=[1e-2, 1e-3]
    )
    fig = sweep_figure(traj, a)
    ax = fig.axes[0]
    gids = [str(line.get_gid()) for line in ax.get_lines()]
    assert sorted(g for g in gids if g.startswith("sweep:")) == [
        f"sweep:{q}" for q in ("lower", "moment", "total", "upper")
    ]
    assert {"tolerance:0.01", "tolerance:0.001"} <= set(gids)
    for tol, row in a.needed.items():
        for q, ans in row.items():
            (mark,) = [line for line in ax.get_lines() if line.get_gid() == f"needed:{q}:{tol:g}"]
            assert mark.get_xdata()[0] == ans.n_elements and mark.get_ydata()[0] == tol
    # the data are the worst-instant errors of the sweep (markers offset sideways by < 4 %)
    (line,) = [line for line in ax.get_lines() if line.get_gid() == "sweep:upper"]
    assert np.allclose(line.get_ydata(), a.sweep["max_error"]["upper"])
    assert np.allclose(line.get_xdata(), [1, 2, 4, 8], rtol=0.04)


def test_split_and_single_are_drawn_once() -> None:
    # One element, zero moment arm: 'single' equals 'split' (physics notes), so the forces figure
    # draws one line named after both.
    traj = read_awebox_csv(EXPORT)
    (a,) = analyse_trajectory(traj, load_case(TEMPLATE, require_segment=False))
    assert coinciding_models(a) == [("split", "single"), ("multi",)]
    fig = forces_figure(traj, a)
    gids = [str(line.get_gid()) for line in fig.axes[0].get_lines()]
    assert gids.count("model:split=single") == 1 and "model:multi" in gids


def test_quantity_restricts_the_answers() -> None:
    result = CliRunner().invoke(
        cli,
        [
            "trajectory",
            EXPORT,
            "--case",
            TEMPLATE,
            "-s",
            "1..8",
            "-t",
            "1e-2",
            "--quantity",
            "upper",
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    seg = json.loads(result.stdout)["segments"][0]
    assert list(seg["elements_needed"]["0.01"]) == ["upper"]
    entry = seg["elements_needed"]["0.01"]["upper"]
    # the same answer as without --quantity (which test_trajectory checks against N and N - 1)
    traj = read_awebox_csv(EXPORT)
    (a,) = analyse_trajectory(
        traj, load_case(TEMPLATE, require_segment=False), sweep=[1, 2, 4, 8], tolerances=[1e-2]
    )
    assert entry["n_elements"] == a.needed[1e-2]["upper"].n_elements
    assert entry["exact"] and not entry["extrapolated"]
