"""``convergence --quadrature A,B,...``: the comparison of rules, as tables, JSON and a figure.

Not a command of its own: :func:`run_comparison` is what ``convergence`` dispatches to when it is
given several quadrature rules.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from .console import shown
from .options import emit_json

if TYPE_CHECKING:
    from ..io.case import Case
    from ..studies.quadratures import OrbitQuadratures, QuadratureComparison


StudyJson = Callable[[Any, Any], dict[str, Any]]


def comparison_json(case: Case, comparison: QuadratureComparison, study_json: StudyJson) -> dict[str, Any]:
    """``{case, path, quadratures: {name: convergence JSON + evaluations}, cheapest, midpoint}``.

    ``study_json`` is ``convergence``'s JSON of one study (passed in: the command owns it).
    """
    from ..studies.convergence import tolerance_key

    quadratures = {}
    for name, study in comparison.studies.items():
        entry = study_json(case, study)
        for row, cost in zip(entry["rows"], comparison.evaluations(name), strict=True):
            row["evaluations"] = int(cost)
        for needed in entry["elements_needed"].values():
            n = needed["n_elements"]
            needed["evaluations"] = None if n is None else int(comparison.evaluations_for(name, n))
        quadratures[name] = {k: v for k, v in entry.items() if k not in ("case", "path")}
    cheapest: dict[str, dict[str, Any]] = {}
    for cheap in comparison.cheapest:
        key = tolerance_key(cheap.tolerance)
        cheapest[key] = {
            "quadrature": cheap.quadrature,
            "n_elements": cheap.n_elements,
            "evaluations": cheap.evaluations,
        }
        if "midpoint" in comparison.studies:
            need = comparison.needed("midpoint", cheap.tolerance)
            cheapest[key]["midpoint"] = {
                "n_elements": need.n_elements,
                "evaluations": need.n_elements,
                "extrapolated": need.extrapolated,
            }
    return {"case": case.name, "path": case.path, "quadratures": quadratures, "cheapest": cheapest}


def _error_text(x: float) -> str:
    return f"{x:.2e}" if math.isfinite(x) else "undefined"


def comparison_tables(case: Case, comparison: QuadratureComparison) -> list[Any]:
    """A table of every rule's errors by evaluations, and one of the cheapest rule per tolerance."""
    from rich.table import Table

    names = list(comparison.studies)
    sweep = comparison.studies[names[0]].sweep
    errors = Table(
        title=f"{shown(case.name)}: largest error / |D_ref| (total, nodes, moment) by quadrature rule",
        title_justify="left",
    )
    errors.add_column("N", justify="right")
    for name in names:
        errors.add_column(f"{name} (evals)", justify="right")
    worst = {name: comparison.worst_error(name) for name in names}
    costs = {name: comparison.evaluations(name) for name in names}
    for i, n in enumerate(sweep.n_elements):
        errors.add_row(str(int(n)), *(f"{_error_text(worst[q][i])} ({costs[q][i]})" for q in names))
    if not all(math.isfinite(float(x)) for q in names for x in worst[q]):
        from .convergence_report import UNDEFINED_NOTE

        errors.caption, errors.caption_justify = UNDEFINED_NOTE, "left"
    cheap = Table(title=f"{shown(case.name)}: the fewest drag evaluations per segment", title_justify="left")
    for col in ("tolerance", "cheapest rule", "N", "evaluations", "midpoint needs"):
        cheap.add_column(col, justify="left" if col == "cheapest rule" else "right")
    for c in comparison.cheapest:
        midpoint = ""
        if "midpoint" in comparison.studies:
            need = comparison.needed("midpoint", c.tolerance)
            if need.n_elements is not None:
                midpoint = f"~{need.n_elements} (extrapolated)" if need.extrapolated else str(need.n_elements)
            else:
                midpoint = "not reached"
        if c.quadrature is None:
            cheap.add_row(f"{c.tolerance:g}", "none reached in the sweep", "", "", midpoint)
        else:
            cheap.add_row(f"{c.tolerance:g}", c.quadrature, str(c.n_elements), str(c.evaluations), midpoint)
    return [errors, cheap]


def run_comparison(
    loaded: Sequence[Case],
    quadratures: Sequence[str],
    ns: Sequence[int] | None,
    rule: str | None,
    tolerances: Sequence[float],
    as_json: bool,
    plot_path: str | None,
    study_json: StudyJson,
) -> None:
    """Compare ``quadratures`` on every case: tables on stdout (or JSON), the figure to ``plot_path``."""
    from ..studies.quadratures import COMPARISON_ELEMENTS, compare_quadratures
    from .console import make_console, say

    results = []
    for case in loaded:
        assert case.states is not None
        results.append(
            (
                case,
                compare_quadratures(
                    case.states,
                    case.environment,
                    quadratures,
                    ns if ns else COMPARISON_ELEMENTS,
                    case.epsilon,
                    rule if rule is not None else case.rule,
                    tolerances,
                ),
            )
        )
    if plot_path is not None:
        from ..figures.convergence import save_figure
        from ..figures.quadratures import quadrature_figure

        save_figure(quadrature_figure([(case.name, c) for case, c in results]), plot_path)
        say(make_console(stderr=True), f"wrote {plot_path}")
    if as_json:
        payload = [comparison_json(case, c, study_json) for case, c in results]
        emit_json(payload[0] if len(payload) == 1 else payload)
        return
    out = make_console()
    for case, c in results:
        for table in comparison_tables(case, c):
            out.print(table)
            out.print()


def orbit_json(orbit: OrbitQuadratures) -> dict[str, Any]:
    """JSON of a trajectory segment's comparison: worst instant per rule and N, cheapest per tolerance."""
    from ..physics.quadrature import evaluations
    from ..studies.convergence import tolerance_key

    return {
        "n_elements": list(orbit.n_elements),
        "rules": {
            name: {
                "evaluations": [evaluations(name, n) for n in orbit.n_elements],
                "max_error": {q: [float(x) for x in v] for q, v in worst.items()},
            }
            for name, worst in orbit.worst.items()
        },
        "cheapest": {
            tolerance_key(c.tolerance): {
                "quadrature": c.quadrature,
                "n_elements": c.n_elements,
                "evaluations": c.evaluations,
                **(
                    {"midpoint": {"n_elements": orbit.reached("midpoint", c.tolerance)}}
                    if "midpoint" in orbit.worst
                    else {}
                ),
            }
            for c in orbit.cheapest
        },
    }


def orbit_table(segment: str, orbit: OrbitQuadratures) -> Any:
    """A rich table: the cheapest fixed rule for the whole orbit, per tolerance."""
    from rich.table import Table

    table = Table(
        title=f"segment {segment}: the cheapest fixed rule for the whole orbit", title_justify="left"
    )
    for col in ("tolerance", "rule", "N", "evaluations", "midpoint needs"):
        table.add_column(col, justify="left" if col == "rule" else "right")
    for c in orbit.cheapest:
        midpoint = ""
        if "midpoint" in orbit.worst:
            n = orbit.reached("midpoint", c.tolerance)
            midpoint = "not in the sweep" if n is None else str(n)
        if c.quadrature is None:
            table.add_row(f"{c.tolerance:g}", "none reached in the sweep", "", "", midpoint)
        else:
            table.add_row(f"{c.tolerance:g}", c.quadrature, str(c.n_elements), str(c.evaluations), midpoint)
    return table
