"""``tetherdrag trajectory``: every segment of an awebox export at every instant."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import IO, Any

import click

from .interrupts import interruptible
from .options import (
    INPUT_FILE,
    case_inputs,
    elements_option,
    emit_json,
    exit_if_strict,
    handle_input_errors,
    json_option,
    parse_sweep,
    parse_tolerances,
    plot_dir_option,
    print_warnings,
    quadrature_option,
    quantity_option,
    rule_option,
    strict_option,
    sweep_option,
    tolerances_option,
)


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
                    q: {
                        "n_elements": ans.n_elements,
                        "exact": ans.exact,
                        "extrapolated": ans.extrapolated,
                        "quantity": q,
                        "predicted": ans.predicted,
                        "exceeded_again_at": ans.exceeded_again_at,
                        "note": ans.note,
                    }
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
            rel = "" if name == "reference" or e_ref == 0.0 else f"{(e - e_ref) / e_ref:+.2%}"
            p.add_row(name, f"{e / 1e3:.4f}", f"{e / period / 1e3:.4f}", rel)
        console.print(p)

        if a.sweep:
            n = Table(
                title="N_E 'multi' needs so that the worst instant of the orbit meets the tolerance",
                title_justify="left",
            )
            n.add_column("tolerance", justify="right")
            shown = list(next(iter(a.needed.values())).keys()) if a.needed else []
            for q in shown:
                n.add_column("all (worst)" if q == "all" else q, justify="right")
            for tol, row in a.needed.items():
                cells = []
                for q in shown:
                    ans = row[q]
                    if ans.n_elements is None:
                        cells.append("n/a")
                    elif not ans.exact:
                        cells.append(f"~{ans.n_elements} (model)")
                    else:
                        cells.append(f"{ans.n_elements}" + (" (beyond)" if ans.extrapolated else ""))
                n.add_row(f"{tol:g}", *cells)
            ns = a.sweep["n_elements"]
            pred = a.sweep.get("predicted_order", {})
            n.caption = (
                f"sweep N_E = {', '.join(str(k) for k in ns)}; each answer evaluated: the smallest N_E of its "
                "bracket (every N, or bisection); '(beyond)': past the sweep, found from the error model "
                "then evaluated; '~ (model)': the error model only\n"
                f"predicted order at the worst instant: {pred.get('cause', '-')}"
            )
            n.caption_justify = "left"
            console.print(n)
        console.print()


def awebox_audit_json(audit: Any) -> list[dict[str, Any]]:
    """``segments[i].awebox`` of ``trajectory --json``, one dictionary per segment of the audit.

    Each ``{MODEL: {"upper", "lower", "residuals": {"force", "moment", "power"}, "own":
    {"force", "moment"}, "n_elements", "note"}}`` (``equals`` for 'homotopy'), the largest values
    over the orbit (:mod:`tetherdrag_cli.studies.audit`); ``None`` where undefined.
    """
    from .report import finite_or_none

    def num(x: float | None) -> float | None:
        return None if x is None else finite_or_none(x)

    out = []
    for seg in audit.segments:
        entry: dict[str, Any] = {}
        for name, m in seg.models.items():
            entry[name] = {
                "upper": num(m.upper),
                "lower": num(m.lower),
                "residuals": {q: num(v) for q, v in m.residuals.items()},
                "own": {q: num(v) for q, v in m.own.items()},
                "n_elements": m.n_elements,
                "note": m.note or None,
            }
            if name == "homotopy":
                entry[name]["equals"] = m.equals
        out.append(entry)
    return out


def _verdict(m: Any) -> str:
    """In words: what the model conserves of its own element drag."""
    return {
        ("force", "moment"): "force, moment",
        ("force",): "force only",
        ("moment",): "moment only",
    }.get(m.conserves, "neither")


def awebox_audit_tables(audit: Any, console: Any) -> None:
    """One table per segment: awebox's exported tether forces, reproduced and judged."""
    from rich.table import Table

    from ..studies.audit import CONSERVED_TOLERANCE, REPRODUCED_TOLERANCE

    def cell(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.2e}"

    if all(not seg.models for seg in audit.segments):
        console.print(
            "awebox's own tether forces: none in the export (outputs_tether_aero_*), nothing to audit"
        )
        console.print()
    for seg in audit.segments:
        if not seg.models:
            continue
        s = seg.segment
        t = Table(
            title=f"segment {s.name}: awebox's own tether forces on this orbit (largest over the orbit)",
            title_justify="left",
        )
        for col in (
            "model",
            "N_E",
            "reproduced",
            "own: force",
            "moment",
            "conserves",
            "truth: force",
            "moment",
            "power",
        ):
            t.add_column(col, justify="left" if col in ("model", "conserves") else "right")
        notes = []
        for name, m in seg.models.items():
            label = name + (" *" if name == audit.in_use else "")
            if name == "homotopy" and m.equals:
                label = f"homotopy = {m.equals}"
            worst = None if m.upper is None or m.lower is None else max(m.upper, m.lower)
            t.add_row(
                label,
                str(m.n_elements),
                cell(worst),
                cell(m.own["force"]),
                cell(m.own["moment"]),
                _verdict(m),
                cell(m.residuals["force"]),
                cell(m.residuals["moment"]),
                cell(m.residuals["power"]),
            )
            if m.note and name != "homotopy":
                notes.append(f"{name}: not reproduced: {m.note}")
        missed = [n for n, m in seg.models.items() if m.upper is not None and not m.reproduced]
        reproduced = [n for n, m in seg.models.items() if m.reproduced]
        notes.insert(
            0,
            f"reproduced: max(upper, lower) of |F_tool - F_awebox| / |D_ref|; to <= {REPRODUCED_TOLERANCE:g}: "
            + (", ".join(reproduced) or "none")
            + (f"; DIFFER: {', '.join(missed)}" if missed else ""),
        )
        notes.append(
            "own: the exported forces against the model's own N_E-element drag, truth: against the reference; "
            "residuals as `check` (force / |D|, moment / (|D| L), power / (|D| |v|max)); conserves: own "
            f"residual <= {CONSERVED_TOLERANCE:g}"
        )
        if audit.in_use:
            notes.append(f"* in use: '{audit.in_use}' (awebox's 'homotopy' output equals it)")
        elif "homotopy" in seg.models:
            notes.append("in use: 'homotopy' equals none of the models exported beside it")
        if seg.absent:
            notes.append(f"absent from the export: {', '.join(seg.absent)}")
        t.caption = "\n".join(notes)
        t.caption_justify = "left"
        console.print(t)
        console.print()


def write_sweep(group: Any, analysis: Any) -> None:
    """``/segments/<id>/sweep``: the N_E sweep and the N_E needed (nothing without a sweep).

    ``n_elements`` (K,); ``max_error/<quantity>`` (K,), the worst-instant error of 'multi';
    ``tolerances`` (T,); ``needed/<quantity>`` (T,) the answers, -1 where there is none, with
    ``needed/<quantity>_exact`` and ``_extrapolated`` (T,) flags; attribute ``predicted_cause``
    and ``predicted_order/<quantity>`` attributes of the ``max_error`` group.
    """
    import numpy as np

    if not analysis.sweep:
        return
    g = group.create_group("sweep")
    g.create_dataset("n_elements", data=np.asarray(analysis.sweep["n_elements"], dtype=np.int64))
    errors = g.create_group("max_error")
    for q, values in analysis.sweep["max_error"].items():
        errors.create_dataset(q, data=np.asarray(values, dtype=float))
    pred = analysis.sweep.get("predicted_order", {})
    g.attrs["predicted_cause"] = pred.get("cause", "")
    for q, v in pred.get("value", {}).items():
        errors.attrs[f"predicted_order_{q}"] = v
    tols = list(analysis.needed)
    g.create_dataset("tolerances", data=np.asarray(tols, dtype=float))
    needed = g.create_group("needed")
    for q in next(iter(analysis.needed.values()), {}):
        answers = [analysis.needed[t][q] for t in tols]
        needed.create_dataset(
            q, data=np.asarray([-1 if a.n_elements is None else a.n_elements for a in answers])
        )
        needed.create_dataset(f"{q}_exact", data=np.asarray([a.exact for a in answers]))
        needed.create_dataset(f"{q}_extrapolated", data=np.asarray([a.extrapolated for a in answers]))


def _write_results(handle: IO[bytes], traj: Any, case: Any, analyses: list[Any]) -> None:
    """Per-instant results in the batch layout, grouped by segment, into the binary file ``handle``
    (a temporary file of :mod:`tetherdrag_cli.io.outputs`, renamed into place by the caller).

    The HDF5 file is built in memory (its size grows with the instants, not with N_E) and then
    written in one piece: HDF5 writing to a full disk itself crashes the process (SIGSEGV in
    h5py's clean-up), a plain write fails with ENOSPC, one line.
    """
    import io

    import h5py
    import numpy as np

    from .. import __version__
    from ..physics.models import QUANTITIES

    image = io.BytesIO()
    with h5py.File(image, "w") as f:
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
            write_sweep(g, a)
    handle.write(image.getbuffer())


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
@click.argument("export", type=INPUT_FILE)
@click.option(
    "--case",
    "template",
    required=True,
    type=INPUT_FILE,
    help="Template case: wind, air, drag, models ([segment] not needed).",
)
@elements_option("N_E of 'multi' (default: the template's).")
@sweep_option("N_E to sweep for the N_E-needed answer: 1,2,4,... or A..B for A, 2A, 4A, ... up to B.")
@tolerances_option(
    "Tolerance(s) of the N_E-needed answer, repeatable or comma-separated (default 1e-2,1e-3,1e-4)."
)
@quantity_option("The error the tolerances apply to; 'all' shows each quantity and the worst of the four.")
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
    type=INPUT_FILE,
    help="CSV with awebox's tether-drag outputs (default: EXPORT's stem + '-tether-drag.csv' if it exists).",
)
@click.option(
    "--out", metavar="FILE", default=None, type=click.Path(), help="Write per-instant results (HDF5)."
)
@plot_dir_option("Write figures (PNG) into this folder.")
@json_option()
@strict_option()
@interruptible
@handle_input_errors
def trajectory(
    export: str,
    template: str,
    elements: int | None,
    sweep: str | None,
    tolerances: tuple[str, ...],
    quantity: str,
    rule: str | None,
    quadrature: tuple[str, ...] | None,
    awebox_outputs: str | None,
    out: str | None,
    plot_dir: str | None,
    as_json: bool,
    strict: bool,
) -> None:
    """Evaluate every tether segment of an awebox trajectory export at every instant.

    Reads EXPORT, a CSV written by awebox's trial.write_to_csv (any tree of kites), takes wind,
    air and drag from the template case, and reports for every segment the largest and the
    cycle-mean error of each model against the reference, the drag power dissipated by the
    tether, and, when the export (or a companion file) holds awebox's own tether-drag outputs,
    how far they are from the tool's numbers for the same model. --sweep answers which N_E the
    orbit needs for each tolerance and quantity (the smallest N_E whose worst-instant error is
    below it, evaluated), stores the sweep in --out and draws it in --plot-dir.

    \b
    Example:
      tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml
      tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml \\
          --sweep 1..32 -t 1e-3 --quantity upper --plot-dir fig/ --out orbit.h5
    """
    from ..io.awebox_csv import read_awebox_csv
    from ..io.case import load_case
    from ..io.outputs import Transaction, check_directory, check_output, refuse_aliases
    from ..physics.plausibility import input_warnings
    from ..studies.audit import audit_trajectory
    from ..studies.convergence import NEEDED_QUANTITIES
    from ..studies.trajectory import DEFAULT_TOLERANCES, analyse_trajectory
    from .console import make_console

    ns = parse_sweep(sweep) if sweep is not None else []
    tols = parse_tolerances(tolerances, DEFAULT_TOLERANCES)
    quantities = NEEDED_QUANTITIES if quantity == "all" else (quantity,)
    # Outputs are checked before anything is read or computed.
    if out:
        check_output(out, "--out")
    if plot_dir:
        check_directory(plot_dir, "--plot-dir")
    case = load_case(template, require_segment=False)
    if quadrature:
        case = dataclasses.replace(case, quadrature=quadrature[0])
    companion = _companion(export, awebox_outputs)
    traj = read_awebox_csv(export, companion)
    figures: list[tuple[str, Path]] = []
    if plot_dir:
        from ..figures.trajectory import figure_paths

        figures = [
            ("--plot-dir", p) for p in figure_paths([s.name for s in traj.segments], plot_dir, sweep=bool(ns))
        ]
    refuse_aliases(
        [("--out", out), *figures],
        [
            ("EXPORT", export),
            ("--case", template),
            ("--awebox-outputs", companion),
            *case_inputs("--case", [case]),
        ],
    )
    analyses = analyse_trajectory(traj, case, elements, rule, ns, tols, quantities=quantities)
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
    # Implausible states and Reynolds numbers outside the correlation, per segment over the orbit.
    warnings = [
        f"segment {a.segment.name}: {m}"
        for a in analyses
        for m in input_warnings(a.evaluation.states, case.environment, a.evaluation)
    ]
    print_warnings(export, warnings)
    refs = [a.evaluation.reference.load for a in analyses if a.evaluation.reference is not None]
    audit = audit_trajectory(traj, case, refs if len(refs) == len(analyses) else None)
    # Every file goes to a temporary file first; all are renamed into place after the output
    # is printed, so an interrupt or a failure leaves none of them.
    with Transaction() as tx:
        if out:
            with tx.file(out, "wb", "--out") as handle:
                _write_results(handle, traj, case, analyses)
        if plot_dir:
            from ..figures.trajectory import write_figures

            write_figures(traj, analyses, plot_dir, transaction=tx)
        if as_json:
            payload = trajectory_json(traj, case, analyses, companion)
            for entry, models in zip(payload["segments"], awebox_audit_json(audit), strict=True):
                entry["awebox"] = models
            payload["awebox_in_use"], payload["awebox_absent"] = audit.in_use, list(audit.absent)
            if orbits:
                from .quadrature_report import orbit_json

                payload["quadratures"] = {name: orbit_json(o) for name, o in orbits.items()}
            emit_json({**payload, "warnings": warnings})
        else:
            _tables(traj, analyses, make_console())
            awebox_audit_tables(audit, make_console())
            if orbits:
                from .quadrature_report import orbit_table

                for name, orbit in orbits.items():
                    make_console().print(orbit_table(name, orbit))
    if out:
        err.print(f"wrote {out}", markup=False, highlight=False)
    if plot_dir:
        n = len(figures)
        err.print(f"wrote {n} figure{'' if n == 1 else 's'} to {plot_dir}", markup=False, highlight=False)
    exit_if_strict(strict, len(warnings))
