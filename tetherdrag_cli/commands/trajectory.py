"""``tetherdrag trajectory``: every segment of an awebox export at every instant."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import click

from .options import (
    InputFailure,
    elements_option,
    emit_json,
    handle_input_errors,
    json_option,
    plot_dir_option,
    quadrature_option,
    rule_option,
)


def _int_list(text: str | None) -> list[int]:
    if not text:
        return []
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputFailure(f"--sweep: expected integers separated by commas, got {text!r}") from None
    if not values or min(values) < 1:
        raise InputFailure(f"--sweep: element counts must be >= 1, got {text!r}")
    return values


def _float_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputFailure(f"--tolerance: expected numbers separated by commas, got {text!r}") from None
    if not values or not all(0 < v < 1 for v in values):
        raise InputFailure(f"--tolerance: tolerances must lie in (0, 1), got {text!r}")
    return values


def _companion(export: str, given: str | None) -> str | None:
    if given:
        return given
    p = Path(export)
    guess = p.with_name(p.stem + "-tether-drag.csv")
    return str(guess) if guess.exists() else None


def trajectory_json(traj: Any, case: Any, analyses: list[Any], companion: str | None) -> dict[str, Any]:
    """The JSON object of ``trajectory --json``."""
    from .report import finite_or_none

    period = float(traj.time[-1] - traj.time[0])
    segments = []
    for a in analyses:
        s = a.segment
        entry: dict[str, Any] = {
            "segment": s.name,
            "node": s.node,
            "parent": s.parent,
            "kind": s.kind,
            "diameter": s.diameter,
            "models": {
                name: {"n_elements": res.n_elements, "rule": res.rule}
                for name, res in a.evaluation.models.items()
            },
            "errors": {
                name: {
                    q: {
                        "max": finite_or_none(e.max),
                        "time_of_max": e.time_of_max,
                        "mean": finite_or_none(e.mean),
                    }
                    for q, e in errs.items()
                }
                for name, errs in a.errors.items()
            },
            "drag_energy": a.drag_energy,
            "mean_drag_power": {k: v / period for k, v in a.drag_energy.items()},
            "reference": {
                "largest_error_estimate": finite_or_none(float(a.evaluation.reference.error_estimate.max())),
                "converged": bool(a.evaluation.reference.converged.all()),
            },
        }
        if a.awebox_deviation:
            entry["awebox"] = a.awebox_deviation
        if a.sweep:
            entry["sweep"] = a.sweep
            entry["elements_needed"] = {
                f"{tol:g}": {
                    q: {"n_elements": ans.n_elements, "extrapolated": ans.extrapolated}
                    for q, ans in row.items()
                }
                for tol, row in a.needed.items()
            }
        segments.append(entry)
    return {
        "export": traj.path,
        "awebox_outputs": companion,
        "template": case.path,
        "instants": len(traj.time),
        "period": period,
        "segments": segments,
    }


def _tables(traj: Any, analyses: list[Any], console: Any) -> None:
    from rich.markup import escape
    from rich.rule import Rule
    from rich.table import Table

    period = float(traj.time[-1] - traj.time[0])
    for a in analyses:
        s = a.segment
        head = (
            f"segment {s.name}: {s.kind} tether from node {s.parent} to node {s.node}, d = {s.diameter * 1e3:.4g} mm, "
            f"{len(traj.time)} instants over {period:.4g} s"
        )
        console.print(Rule(head, align="left"))
        t = Table(title="error against the reference along the orbit", title_justify="left")
        for col in ("model", "N_E", "rule", "quantity", "largest", "at t [s]", "cycle mean"):
            t.add_column(escape(col), justify="left" if col in ("model", "rule", "quantity") else "right")
        models = a.evaluation.models
        for k, (name, errs) in enumerate(a.errors.items()):
            for j, (q, e) in enumerate(errs.items()):
                t.add_row(
                    name if j == 0 else "",
                    str(models[name].n_elements) if j == 0 else "",
                    models[name].rule if j == 0 else "",
                    q,
                    f"{e.max:.3e}",
                    f"{e.time_of_max:.4f}",
                    f"{e.mean:.3e}",
                    end_section=j == len(errs) - 1 and k < len(a.errors) - 1,
                )
        ref = a.evaluation.reference
        t.caption = (
            "errors: |x - x_ref| / |D_ref| at each instant; cycle mean: time-weighted (trapezoidal)\n"
            f"reference: largest error estimate {float(ref.error_estimate.max()):.2e}"
            + ("" if ref.converged.all() else f", NOT CONVERGED at {int((~ref.converged).sum())} instants")
        )
        t.caption_justify = "left"
        console.print(t)

        p = Table(title="drag power dissipated by the tether, -(F_u . v_u + F_l . v_l)", title_justify="left")
        for col in ("model", "energy over the cycle [kJ]", "mean power [kW]", "vs reference"):
            p.add_column(escape(col), justify="left" if col == "model" else "right")
        e_ref = a.drag_energy["reference"]
        for name in ("reference", *models):
            e = a.drag_energy[name]
            rel = "" if name == "reference" else f"{(e - e_ref) / e_ref:+.2%}"
            p.add_row(name, f"{e / 1e3:.4f}", f"{e / period / 1e3:.4f}", rel)
        console.print(p)

        if a.awebox_deviation:
            w = Table(
                title="awebox's own outputs against the tool, evaluated like awebox", title_justify="left"
            )
            for col in (
                "awebox model",
                "tool",
                "upper: largest |dF|/|D_ref|",
                "lower: largest |dF|/|D_ref|",
                "verdict",
            ):
                w.add_column(col, justify="left" if col in ("awebox model", "tool", "verdict") else "right")
            for model, dev in a.awebox_deviation.items():
                tool = (
                    "split, half-half, N_E = 1"
                    if model == "split"
                    else f"multi, lever rule, N_E = {models['multi'].n_elements}"
                )
                worst = max(dev.values())
                verdict = "agree (<= 1e-9)" if worst <= 1e-9 else "DIFFER"
                w.add_row(model, tool, f"{dev['upper']:.2e}", f"{dev['lower']:.2e}", verdict)
            w.caption = (
                "Both sides evaluate the same interpolated states; a difference means different physics "
                "(air, wind, N_E, C_D) in the template."
            )
            w.caption_justify = "left"
            console.print(w)

        if a.sweep:
            n = Table(
                title="N_E 'multi' needs so that the worst instant of the orbit meets the tolerance",
                title_justify="left",
            )
            n.add_column("tolerance", justify="right")
            for q in ("upper", "lower", "total"):
                n.add_column(f"{q}", justify="right")
            for tol, row in a.needed.items():
                cells = []
                for q in ("upper", "lower", "total"):
                    ans = row[q]
                    if ans.n_elements is None:
                        cells.append("n/a")
                    else:
                        cells.append(
                            f"~{ans.n_elements} (extrapolated)" if ans.extrapolated else str(ans.n_elements)
                        )
                n.add_row(f"{tol:g}", *cells)
            ns = a.sweep["n_elements"]
            n.caption = (
                f"sweep N_E = {', '.join(str(k) for k in ns)}; answers within the sweep are exact (bisection between sweep "
                "points); beyond it, extrapolated with the order of the last two points"
            )
            n.caption_justify = "left"
            console.print(n)
        console.print()


def _write_results(path: str, traj: Any, case: Any, analyses: list[Any]) -> None:
    """Per-instant results in the batch layout, grouped by segment; written atomically."""
    import h5py
    import numpy as np

    from .. import __version__
    from ..physics.models import QUANTITIES

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["tetherdrag_version"] = __version__
            f.attrs["export"] = traj.path
            f.attrs["template"] = case.path
            f.attrs["command_line"] = " ".join(sys.argv)
            f.create_dataset("time", data=traj.time)
            for a in analyses:
                g = f.create_group(f"segments/{a.segment.name}")
                g.attrs.update({"node": a.segment.node, "parent": a.segment.parent, "kind": a.segment.kind})
                g.attrs["diameter"] = a.segment.diameter
                results = g.create_group("results")
                ev = a.evaluation
                groups = {
                    name: (res.forces, res.error, res.n_elements, res.rule) for name, res in ev.models.items()
                }
                groups["reference"] = (ev.reference_forces, None, 0, ev.rule)
                for name, (forces, error, n, rule) in groups.items():
                    m = results.create_group(name)
                    m.attrs["rule"] = rule
                    if name != "reference":
                        m.attrs["n_elements"] = n
                    for q in ("total", "moment", "upper", "lower"):
                        m.create_dataset(q, data=forces.get(q), compression="gzip")
                    if error is not None:
                        for q in QUANTITIES:
                            m.create_dataset(f"error/{q}", data=error[q], compression="gzip")
                results["reference"].create_dataset("error_estimate", data=ev.reference.error_estimate)
                results["reference"].create_dataset("converged", data=np.asarray(ev.reference.converged))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _orbit_quadratures(
    traj: Any, case: Any, analyses: list[Any], quadratures: tuple[str, ...], ns: list[int], tols: list[float]
) -> dict[str, Any]:
    """Per segment: which of ``quadratures`` is the cheapest fixed rule for the whole orbit."""
    from ..studies.quadratures import COMPARISON_ELEMENTS, orbit_quadratures

    out = {}
    for a in analyses:
        ev = a.evaluation
        out[a.segment.name] = orbit_quadratures(
            traj.states(a.segment),
            case.environment,
            ev.reference_forces,
            case.epsilon,
            ev.rule,
            quadratures,
            ns or COMPARISON_ELEMENTS,
            tols,
        )
    return out


@click.command()
@click.argument("export", type=click.Path(dir_okay=False))
@click.option(
    "--case",
    "template",
    required=True,
    type=click.Path(dir_okay=False),
    help="Template case: wind, air, drag, models ([segment] not needed).",
)
@elements_option("N_E of 'multi' (default: the template's).")
@click.option(
    "--sweep",
    default=None,
    help="Comma-separated N_E to sweep for the N_E-needed answer, e.g. 1,2,4,8,16,32.",
)
@click.option(
    "--tolerance", default="1e-2,1e-3,1e-4", show_default=True, help="Tolerances of the N_E-needed answer."
)
@rule_option("Split rule of 'single' and 'multi' (default: the template's).")
@quadrature_option(
    "Quadrature rule of 'multi' (default: the template's); several: the first is evaluated, and "
    "a table names the fixed rule that is the cheapest for the whole orbit at each --tolerance "
    "(over --sweep, default 1..16 and up to 1024).",
    many=True,
)
@click.option(
    "--awebox-outputs",
    default=None,
    type=click.Path(dir_okay=False),
    help="CSV with awebox's tether-drag outputs (default: EXPORT's stem + '-tether-drag.csv' if it exists).",
)
@click.option(
    "--out", default=None, type=click.Path(dir_okay=False), help="Write per-instant results (HDF5)."
)
@plot_dir_option("Write figures (PNG) into this folder.")
@json_option()
@handle_input_errors
def trajectory(
    export: str,
    template: str,
    elements: int | None,
    sweep: str | None,
    tolerance: str,
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    awebox_outputs: str | None,
    out: str | None,
    plot_dir: str | None,
    as_json: bool,
) -> None:
    """Evaluate every tether segment of an awebox trajectory export at every instant.

    Reads EXPORT, a CSV written by awebox's trial.write_to_csv (any tree of kites), takes wind,
    air and drag from the template case, and reports for every segment the largest and the
    cycle-mean error of each model against the reference, the drag power dissipated by the
    tether, and, when the export (or a companion file) holds awebox's own tether-drag outputs,
    how far they are from the tool's numbers for the same model. --sweep answers which N_E the
    orbit needs for each tolerance.

    \b
    Example:
      tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml
      tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml \\
          --sweep 1,2,4,8,16,32 --plot-dir fig/ --out orbit.h5
    """
    from ..io.awebox_csv import read_awebox_csv
    from ..io.case import load_case
    from ..studies.trajectory import analyse_trajectory
    from .console import make_console

    ns = _int_list(sweep)
    tols = _float_list(tolerance)
    case = load_case(template, require_segment=False)
    if quadrature:
        case = dataclasses.replace(case, quadrature=quadrature[0])
    companion = _companion(export, awebox_outputs)
    traj = read_awebox_csv(export, companion)
    analyses = analyse_trajectory(traj, case, elements, rule, ns, tols)
    orbits = (
        _orbit_quadratures(traj, case, analyses, quadrature, ns, tols)
        if quadrature and len(quadrature) > 1
        else {}
    )
    err = make_console(stderr=True)
    for a in analyses:
        ref = a.evaluation.reference
        assert ref is not None
        if not ref.converged.all():
            err.print(
                f"warning: segment {a.segment.name}: the reference missed its tolerance at "
                f"{int((~ref.converged).sum())} instants (largest estimate {float(ref.error_estimate.max()):.2e})"
            )
    if out:
        _write_results(out, traj, case, analyses)
    if plot_dir:
        from ..figures.trajectory import write_figures

        written = write_figures(traj, analyses, plot_dir)
        if not as_json:
            err.print(f"wrote {len(written)} figures to {plot_dir}")
    if as_json:
        payload = trajectory_json(traj, case, analyses, companion)
        if orbits:
            from .quadrature_report import orbit_json

            payload["quadratures"] = {name: orbit_json(o) for name, o in orbits.items()}
        emit_json(payload)
        return
    _tables(traj, analyses, make_console())
    if orbits:
        from .quadrature_report import orbit_table

        for name, orbit in orbits.items():
            make_console().print(orbit_table(name, orbit))
    if out:
        err.print(f"wrote {out}")
