"""`tetherdrag trajectory` with `[tether]`: the flexible main tether at every instant of an export.

The export is the shipped awebox run, every 20th row (20 instants over the cycle, both phases),
so that the shapes take little time. The per-instant errors are checked against
:func:`~tetherdrag_cli.physics.flexible.solve_shapes` called on each instant alone, with the tension
computed here from the export's own columns (``z_lambda10_0 |q10|``, awebox's convention, see
tests/io/test_awebox_tension.py); the largest, where it is, its phase (the sign of the export's
``x_dl_t_0``) and the mean follow from those values with numpy.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import CASES, ROOT, run, write
from rich.console import Console

from tetherdrag_cli.commands.trajectory_report import flexible_orbit_table
from tetherdrag_cli.figures.trajectory import flexible_figure
from tetherdrag_cli.io.case import load_case_file
from tetherdrag_cli.physics import flexible as flexible_module
from tetherdrag_cli.physics.flexible import FlexibleResult
from tetherdrag_cli.studies import trajectory as trajectory_module
from tetherdrag_cli.studies.runs import load_trajectory, run_trajectory

EXPORT = ROOT / "tests" / "data" / "awebox-single-kite.csv"
TETHER = (
    "\n[tether]\ndensity = 970.0    # awebox's default params.tether.rho\ntension = 1000.0   # not used\n"
)
STEP = 20


def _rows() -> tuple[list[str], list[list[str]]]:
    with open(EXPORT, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1::STEP]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The thinned export and the shipped template with ``[tether]``."""
    folder = tmp_path_factory.mktemp("flexible")
    header, body = _rows()
    export = folder / "export.csv"
    with open(export, "w", newline="") as f:
        csv.writer(f).writerows([header, *body])
    template = folder / "template.toml"
    template.write_text((CASES / "awebox-single-kite.toml").read_text() + TETHER)
    return export, template


def _expected_columns() -> dict[str, np.ndarray]:
    """time, tension = lambda |q| and dl_t of the thinned export, read with the csv module."""
    header, body = _rows()

    def col(name: str) -> np.ndarray:
        j = header.index(name)
        return np.array([float(r[j]) for r in body])

    q = np.stack([col(f"x_q10_{k}") for k in range(3)], axis=-1)
    return {
        "time": col("time"),
        "tension": col("z_lambda10_0") * np.sqrt(np.einsum("tk,tk->t", q, q)),
        "dl_t": col("x_dl_t_0"),
    }


@pytest.fixture(scope="module")
def orbit(files: tuple[Path, Path]):
    export, template = files
    traj, case, _ = load_trajectory(str(export), str(template))
    return traj, case, trajectory_module.analyse_flexible(traj, case)


def test_each_instant_equals_solve_shapes_of_that_instant(orbit) -> None:
    traj, case, flex = orbit
    expected = _expected_columns()
    assert flex is not None and flex.segment.name == "10" and flex.column == "z_lambda10_0"
    np.testing.assert_allclose(flex.tension, expected["tension"], rtol=1e-13, atol=0)
    states = traj.states(traj.segments[0])
    # The template's own tension (1 kN) is replaced by the export's at every instant.
    spec = case.tether
    assert spec is not None and spec.tension == 1000.0
    for i in (0, 7, len(states) - 1):
        alone = flexible_module.solve_shapes(
            states.take([i]), case.environment, spec, case.epsilon, tension=expected["tension"][i]
        )
        assert bool(alone.converged[0]) and bool(flex.converged[i])
        # Two solves of the same state, each to rtol 1e-8 of |D_ref| (DEFAULT_SHAPE_RTOL).
        for field in ("straight_error_upper", "straight_error_lower", "sag", "tension_lower"):
            a, b = float(getattr(alone, field)[0]), float(getattr(flex.result, field)[i])
            scale = 1.0 if field.startswith("straight") else abs(b)
            assert abs(a - b) <= 1e-7 * scale, (i, field, a, b)


def test_largest_error_where_and_phase(orbit) -> None:
    traj, _, flex = orbit
    expected = _expected_columns()
    time, dl_t = expected["time"], expected["dl_t"]
    assert (dl_t > 0).any() and (dl_t < 0).any()  # both phases among the instants
    for q, values in (
        ("upper", flex.result.straight_error_upper),
        ("lower", flex.result.straight_error_lower),
        ("max", np.fmax(flex.result.straight_error_upper, flex.result.straight_error_lower)),
    ):
        e = flex.extremes[q]
        i = int(np.argmax(values))
        assert e.max == values[i] and e.time_of_max == time[i]
        assert e.phase == ("reel-out" if dl_t[i] > 1e-6 else "reel-in" if dl_t[i] < -1e-6 else "turning")
        # All converged: the time-weighted mean is numpy's trapezoid over the cycle.
        assert e.mean == pytest.approx(np.trapezoid(values, time) / (time[-1] - time[0]), rel=1e-12)
    worst = np.fmax(flex.result.straight_error_upper, flex.result.straight_error_lower)
    assert flex.phase_max == {"reel-out": worst[dl_t > 1e-6].max(), "reel-in": worst[dl_t < -1e-6].max()}


def _cli(files: tuple[Path, Path], tmp_path: Path, *extra: str):
    export, template = files
    out = tmp_path / "orbit.h5"
    result = run("trajectory", str(export), "--case", str(template), "--json", "--out", str(out), *extra)
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout), out


def test_json_and_hdf5(files: tuple[Path, Path], tmp_path: Path, orbit) -> None:
    _, _, flex = orbit
    expected = _expected_columns()
    data, out = _cli(files, tmp_path)
    block = data["segments"][0]["flexible"]
    errors = flex.result
    worst = np.fmax(errors.straight_error_upper, errors.straight_error_lower)
    i = int(np.argmax(worst))
    assert block["straight_error"]["max"]["max"] == pytest.approx(worst[i], rel=1e-12)
    assert block["straight_error"]["max"]["time_of_max"] == expected["time"][i]
    assert block["tension_source"]["column"] == "z_lambda10_0"
    assert block["tension_source"]["template_not_used"] == "tension = 1000 N"
    assert block["tension_upper"]["min"] == pytest.approx(expected["tension"].min(), rel=1e-13)
    assert block["tension_upper"]["max"] == pytest.approx(expected["tension"].max(), rel=1e-13)
    assert block["not_converged"] == {"count": 0, "first_time": None, "reasons": []}
    assert block["max_by_phase"]["reel-in"] == pytest.approx(worst[expected["dl_t"] < 0].max(), rel=1e-12)
    assert block["instants"] == block["converged"] == len(expected["time"])
    assert block["sag"]["max"] == pytest.approx(float(np.max(errors.sag)), rel=1e-12)
    with h5py.File(out) as f:
        g = f["segments/10/flexible"]
        np.testing.assert_allclose(g["tension"][()], expected["tension"], rtol=1e-13)
        np.testing.assert_array_equal(g["reel_speed"][()], expected["dl_t"])
        np.testing.assert_allclose(g["straight_error"][()], worst, rtol=1e-12)
        for name in ("straight_error_upper", "straight_error_lower", "sag", "length", "tension_lower"):
            np.testing.assert_allclose(g[name][()], getattr(errors, name), rtol=1e-12)
        for name in ("upper", "lower", "straight_upper", "straight_lower"):
            assert g[name].shape == (len(expected["time"]), 3) and g[name].attrs["unit"] == "N"
        assert g["converged"][()].all() and g.attrs["tension_column"] == "z_lambda10_0"
        assert g["sag"].attrs["unit"] == "m" and g["straight_error"].attrs["unit"] == "1"


def test_a_shape_that_did_not_converge_is_reported_and_left_out(
    files: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = trajectory_module.solve_shapes
    expected = _expected_columns()
    found: dict[str, int] = {}

    def one_missed(*args, **kwargs) -> FlexibleResult:
        result = real(*args, **kwargs)
        worst = np.fmax(result.straight_error_upper, result.straight_error_lower)
        j = found.setdefault("j", int(np.argmax(worst)))  # the largest error, so that leaving it out shows
        converged = result.converged.copy()
        converged[j] = False
        fields = {}
        for name in ("upper", "lower", "straight_error_upper", "straight_error_lower", "sag", "length"):
            values = getattr(result, name).copy()
            values[j] = np.nan
            fields[name] = values
        reason = tuple("stand-in: not converged" if k == j else r for k, r in enumerate(result.reason))
        return replace(result, converged=converged, reason=reason, **fields)

    monkeypatch.setattr(trajectory_module, "solve_shapes", one_missed)
    export, template = files
    traj, case, _ = load_trajectory(str(export), str(template))
    flex = run_trajectory(traj, case)
    assert flex.flexible is not None
    j = found["j"]
    e = flex.flexible.extremes["max"]
    others = np.delete(
        np.fmax(flex.flexible.result.straight_error_upper, flex.flexible.result.straight_error_lower), j
    )
    assert e.max == np.nanmax(others) and math.isfinite(e.mean)
    assert any("did not converge at 1 of 20 instants" in w and "stand-in" in w for w in flex.warnings)
    data, _ = _cli(files, tmp_path)
    block = data["segments"][0]["flexible"]
    assert block["not_converged"] == {
        "count": 1,
        "first_time": expected["time"][j],
        "reasons": ["stand-in: not converged"],
    }
    assert block["converged"] == 19
    assert any("did not converge" in w for w in data["warnings"])
    text = io.StringIO()
    flexible_orbit_table(flex.flexible, traj.time, Console(file=text, width=200))
    assert "NOT CONVERGED at 1 of 20 instants" in text.getvalue()


def test_tether_on_an_export_without_multiplier_is_refused(files: tuple[Path, Path], tmp_path: Path) -> None:
    header, body = _rows()
    j = header.index("z_lambda10_0")
    export = tmp_path / "no-lambda.csv"
    with open(export, "w", newline="") as f:
        csv.writer(f).writerows([header[:j] + header[j + 1 :], *(r[:j] + r[j + 1 :] for r in body)])
    result = run("trajectory", str(export), "--case", str(files[1]), "--out", str(tmp_path / "o.h5"))
    assert result.exit_code == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"Error: {export}: column z_lambda10_0: missing")
    assert not (tmp_path / "o.h5").exists()


def test_an_angular_velocity_that_the_orbit_contradicts_is_refused(
    files: tuple[Path, Path], tmp_path: Path
) -> None:
    text = (CASES / "awebox-single-kite.toml").read_text()
    # The template's own [segment] (row 81 of the export) turns at this omega; other rows do not.
    case = load_case_file(CASES / "awebox-single-kite.toml")
    assert case.states is not None
    from tetherdrag_cli.physics.tether import chord_rotation

    omega = chord_rotation(case.states)[0].tolist()
    template = write(tmp_path, text + TETHER + f"angular_velocity = {omega!r}\n")
    result = run("trajectory", str(files[0]), "--case", template)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "[tether] angular_velocity" in lines[0] and "row 2 of" in lines[0]


def test_figure(orbit) -> None:
    traj, _, flex = orbit
    fig = flexible_figure(traj, flex)
    gids = {line.get_gid() for ax in fig.axes for line in ax.get_lines()}
    assert {"error:upper", "error:lower", "largest", "tension", "tension-lower", "sag"} <= gids
    top = fig.axes[0]
    (largest,) = [ln for ln in top.get_lines() if ln.get_gid() == "largest"]
    e = flex.extremes["max"]
    assert list(largest.get_xdata()) == [e.time_of_max] and list(largest.get_ydata()) == [e.max]
