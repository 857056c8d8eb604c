"""Presentation of ``tetherdrag trajectory``: its JSON, its tables and its messages. No physics here."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .options import emit_json

if TYPE_CHECKING:
    from ..studies.runs import TrajectoryRun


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


#: The note under the orbit's errors when some are undefined.
UNDEFINED_ORBIT = (
    "undefined: the reference drag is zero (|D_ref| = 0) at every instant (largest) or at some (cycle mean): "
    "an error relative to it is undefined there"
)


def trajectory_tables(traj: Any, analyses: list[Any], console: Any) -> None:
    """Per segment: the errors along the orbit, the drag power and, with a sweep, the N_E needed."""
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
            t.add_column(col, justify="left" if col in ("model", "rule", "quantity") else "right")
        models = a.evaluation.models
        for k, (name, errs) in enumerate(a.errors.items()):
            for j, (q, e) in enumerate(errs.items()):
                t.add_row(
                    name if j == 0 else "",
                    str(models[name].n_elements) if j == 0 else "",
                    models[name].rule if j == 0 else "",
                    q,
                    f"{e.max:.3e}" if math.isfinite(e.max) else "undefined",
                    f"{e.time_of_max:.4f}" if math.isfinite(e.max) else "-",
                    f"{e.mean:.3e}" if math.isfinite(e.mean) else "undefined",
                    end_section=j == len(errs) - 1 and k < len(a.errors) - 1,
                )
        ref = a.evaluation.reference
        undefined = any(not math.isfinite(e.mean) for errs in a.errors.values() for e in errs.values())
        t.caption = (
            "errors: |x - x_ref| / |D_ref| at each instant; cycle mean: time-weighted (trapezoidal)\n"
            f"reference: largest error estimate {float(ref.error_estimate.max()):.2e}"
            + ("" if ref.converged.all() else f", NOT CONVERGED at {int((~ref.converged).sum())} instants")
            + (f"\n{UNDEFINED_ORBIT}" if undefined else "")
        )
        t.caption_justify = "left"
        console.print(t)

        p = Table(title="drag power dissipated by the tether, -(F_u . v_u + F_l . v_l)", title_justify="left")
        for col in ("model", "energy over the cycle [kJ]", "mean power [kW]", "vs reference"):
            p.add_column(col, justify="left" if col == "model" else "right")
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
            unanswered = sorted(
                {ans.note for row in a.needed.values() for ans in row.values() if ans.n_elements is None}
            )
            n.caption = (
                f"sweep N_E = {', '.join(str(k) for k in ns)}; each answer evaluated: the smallest N_E of its "
                "bracket (every N, or bisection); '(beyond)': past the sweep, found from the error model "
                "then evaluated; '~ (model)': the error model only\n"
                f"predicted order at the worst instant: {pred.get('cause', '-')}"
                + "".join(f"\nn/a: {note}" for note in unanswered)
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
        return "n/a" if x is None or not math.isfinite(x) else f"{x:.2e}"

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


def _range(values: Any, usable: Any) -> dict[str, float | None]:
    """``{"min", "max"}`` of ``values`` over the ``usable`` instants (null without any)."""
    from .report import finite_or_none

    picked = values[usable]
    if not picked.size:
        return {"min": None, "max": None}
    return {"min": finite_or_none(float(picked.min())), "max": finite_or_none(float(picked.max()))}


def flexible_orbit_json(orbit: Any, time: Any) -> dict[str, Any]:
    """``segments[i].flexible`` of ``trajectory --json`` for the main tether with ``[tether]``.

    The straight-segment error of each node and the larger of the two (``max``, ``time_of_max``
    [s], ``phase`` at it, ``mean``: over the converged instants), the ranges of the tension given
    (N), of the sag and length (m) over the converged instants, the instants that did not
    converge (count, first time, reasons), where the tension comes from, and the largest
    ``lumped_share`` (the upper node's share of the loads along the chord, over the tension).
    """
    from .report import finite_or_none

    r = orbit.result
    ok = r.converged
    missed = [int(i) for i in range(len(ok)) if not ok[i]]
    return {
        "tension_source": {
            "column": orbit.column,
            "convention": "tension at the upper node = lambda |q_u - q_l| [N] (awebox's tether_force output)",
            "template_not_used": orbit.template_value,
        },
        "phase_source": orbit.reel_speed_source,
        "straight_error": {
            q: {
                "max": finite_or_none(e.max),
                "time_of_max": finite_or_none(e.time_of_max),
                "phase": e.phase or None,
                "mean": finite_or_none(e.mean),
            }
            for q, e in orbit.extremes.items()
        },
        "max_by_phase": {phase: finite_or_none(v) for phase, v in orbit.phase_max.items()},
        "tension_upper": _range(orbit.tension, np.isfinite(orbit.tension)),
        "tension_lower": _range(r.tension_lower, ok),
        "sag": _range(r.sag, ok),
        "length": _range(r.length, ok),
        "estimate_max": _range(r.estimate, ok)["max"],
        "lumped_share_max": _range(orbit.lumped_share, ok)["max"],
        "instants": len(ok),
        "converged": len(ok) - len(missed),
        "not_converged": {
            "count": len(missed),
            "first_time": float(time[missed[0]]) if missed else None,
            "reasons": sorted({r.reason[i] for i in missed}),
        },
    }


def flexible_orbit_table(orbit: Any, time: Any, console: Any) -> None:
    """The flexible main tether against its straight segment along the cycle: one table."""
    from rich.table import Table

    data = flexible_orbit_json(orbit, time)
    s = orbit.segment
    t = Table(
        title=f"segment {s.name}: the flexible tether against the straight segment at every instant "
        f"(tension from the export's {orbit.column})",
        title_justify="left",
    )
    for col in ("straight-segment error", "largest", "at t [s]", "phase", "cycle mean"):
        t.add_column(col, justify="left" if col in ("straight-segment error", "phase") else "right")
    names = {"upper": "upper node", "lower": "lower node", "max": "either node"}
    by_phase = "; ".join(
        f"{phase} {v:.3e}" if math.isfinite(v) else f"{phase}: no instant"
        for phase, v in orbit.phase_max.items()
    )
    for q, e in orbit.extremes.items():
        defined = math.isfinite(e.max)
        t.add_row(
            names[q],
            f"{e.max:.3e}" if defined else "undefined",
            f"{e.time_of_max:.4f}" if defined else "-",
            e.phase or "-",
            f"{e.mean:.3e}" if math.isfinite(e.mean) else "undefined",
        )

    def span(key: str, unit: str, fmt: str = "{:.4g}") -> str:
        low, high = data[key]["min"], data[key]["max"]
        return "-" if low is None else f"{fmt.format(low)} to {fmt.format(high)} {unit}"

    missing = data["not_converged"]
    lines = [
        "error: |P (F_flexible - F_straight)| / |D_ref| per node, P normal to the chord; over the converged "
        "instants; phase from the sign of "
        + ("dl_t" if orbit.reel_speed_source.startswith("x_") else "the chord's stretching rate"),
        f"tension at the upper node {span('tension_upper', 'N')} (lambda |q_u - q_l|; the template's "
        f"{orbit.template_value} is not used); at the lower node {span('tension_lower', 'N')}",
        f"largest of either node by phase: {by_phase}",
        f"sag {span('sag', 'm')}; length L_t {span('length', 'm', '{:.6g}')}; largest estimated error of the shape "
        + ("-" if data["estimate_max"] is None else f"{data['estimate_max']:.1e}"),
        "awebox's tension leaves the upper node's share of the tether's loads on the node: up to "
        + ("-" if data["lumped_share_max"] is None else f"{data['lumped_share_max']:.2%}")
        + " of the tension along the chord",
    ]
    if missing["count"]:
        lines.append(
            f"NOT CONVERGED at {missing['count']} of {data['instants']} instants (first t = "
            f"{missing['first_time']:.6g} s), left out of the largest and the mean"
        )
    t.caption = "\n".join(lines)
    t.caption_justify = "left"
    console.print(t)
    console.print()


def reference_warnings(run: TrajectoryRun, console: Any) -> None:
    """One line per segment whose reference missed its tolerance at some instants."""
    for a in run.analyses:
        ref = a.evaluation.reference
        assert ref is not None
        if not ref.converged.all():
            console.print(
                f"warning: segment {a.segment.name}: the reference missed its tolerance at "
                f"{int((~ref.converged).sum())} instants (largest estimate {float(ref.error_estimate.max()):.2e})"
            )


def present(run: TrajectoryRun, companion: str | None, as_json: bool) -> None:
    """The JSON object on stdout (with ``as_json``), else the tables."""
    from .console import make_console

    traj, analyses = run.trajectory, run.analyses
    if as_json:
        payload = trajectory_json(traj, run.case, analyses, companion)
        for entry, models in zip(payload["segments"], awebox_audit_json(run.audit), strict=True):
            entry["awebox"] = models
        payload["awebox_in_use"], payload["awebox_absent"] = run.audit.in_use, list(run.audit.absent)
        if run.orbits:
            from .quadrature_report import orbit_json

            payload["quadratures"] = {name: orbit_json(o) for name, o in run.orbits.items()}
        if run.flexible is not None:
            for entry in payload["segments"]:
                if entry["segment"] == run.flexible.segment.name:
                    entry["flexible"] = flexible_orbit_json(run.flexible, traj.time)
        emit_json({**payload, "warnings": run.warnings})
    else:
        trajectory_tables(traj, analyses, make_console())
        if run.flexible is not None:
            flexible_orbit_table(run.flexible, traj.time, make_console())
        awebox_audit_tables(run.audit, make_console())
        if run.orbits:
            from .quadrature_report import orbit_table

            for name, orbit in run.orbits.items():
                make_console().print(orbit_table(name, orbit))
