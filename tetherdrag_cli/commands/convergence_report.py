"""Presentation of ``tetherdrag convergence``: its JSON, its tables, its progress bar. No physics here."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

from .console import shown
from .options import emit_json

if TYPE_CHECKING:
    from ..io.case import Case
    from ..studies.convergence import Convergence, Progress
    from ..studies.elements_needed import ElementsNeeded
    from ..studies.straight_floor import StraightFloor

#: The sweep must take longer than this before a progress bar appears [s].
PROGRESS_DELAY = 0.5

QUANTITY_LABELS = {
    "total": "total D",
    "upper": "upper F_u",
    "lower": "lower F_l",
    "moment": "moment tau",
}
STATUS_TEXT = {
    "fit": "in fit",
    "outside fit": "",
    "near floor": "near floor, not fitted",
    "at floor": "AT FLOOR",
    "undefined": "undefined (|D_ref| = 0)",
}


#: The note under a table that shows an undefined relative error or floor.
UNDEFINED_NOTE = (
    "undefined, '-': the reference drag is zero (|D_ref| = 0), so an error relative to it is undefined"
)


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _vec(v: Any) -> list[float | None]:
    return [_num(x) for x in v]


def convergence_json(case: Case, c: Convergence) -> dict[str, Any]:
    """The JSON object of ``convergence --json`` (the contract of the issue, plus extra keys)."""
    from ..physics.models import QUANTITIES
    from ..studies.convergence import tolerance_key

    s = c.sweep
    rows = []
    for i, n in enumerate(s.n_elements):
        rows.append(
            {
                "n_elements": int(n),
                "model": "split = single" if n == 1 else "multi",
                "error": {q: _num(s.error[q][i]) for q in QUANTITIES},
                "floor": {q: _num(s.floor[q][i]) for q in QUANTITIES},
                "smoothing_bias": {q: _num(s.smoothing_bias[q][i]) for q in QUANTITIES},
                "status": str(s.status[i]),
            }
        )
    needed = {tolerance_key(e.tolerance): _needed_json(e) for e in c.needed}
    if c.straight is not None:
        for e in c.needed:
            needed[tolerance_key(e.tolerance)].update(
                below_straight_floor=c.straight.below_floor(e), straight_note=straight_answer(e, c.straight)
            )
    p = c.predicted
    predicted = {
        "value": {q: p.value[q] for q in QUANTITIES},
        "cause": p.cause,
        "singular_exponent": p.singular,
        "oscillating": p.oscillating,
        "preasymptotic": p.preasymptotic,
        "asymptotic_from": p.asymptotic_from,
        "features": list(p.features),
    }
    models = {
        q: {
            "kind": m.kind,
            "exponents": list(m.exponents),
            "fit_range": list(m.fit_range) if m.fit_range is not None else None,
            "note": m.note,
        }
        for q, m in c.models.items()
    }
    richardson = None
    if c.richardson is not None:
        richardson = {
            "n_elements": list(c.richardson.n_elements),
            "difference_from_reference": {q: _num(c.richardson.difference[q]) for q in QUANTITIES},
            **{q: _vec(c.richardson.values[q]) for q in QUANTITIES},
        }
    ref = c.reference
    out = {
        "case": case.name,
        "path": case.path,
        "rule": c.rule,
        "quadrature": c.quadrature,
        "epsilon": c.epsilon,
        "length": c.length,
        "rows": rows,
        "description": case.description,
        "observed_order": {q: _num(c.fit.order[q]) for q in QUANTITIES},
        "predicted_order": predicted,
        "oscillating": c.is_oscillating,
        "oscillation_count": dict(c.oscillating),
        "error_model": models,
        "quantity": c.quantity,
        "fit_range": list(c.fit.fit_range) if c.fit.fit_range is not None else None,
        "fit": {
            "stable": c.fit.stable,
            "reason": c.fit.reason,
            "coefficient": {q: _num(c.fit.coefficient[q]) for q in QUANTITIES},
            "slope_spread": {q: _num(c.fit.slope_spread[q]) for q in QUANTITIES},
        },
        "elements_needed": needed,
        "richardson": richardson,
        "reference": {
            "error_estimate": _num(ref.error_estimate),
            "tolerance": ref.tolerance,
            "converged": ref.converged,
            "n_intervals": ref.n_intervals,
            "tightened": ref.tightened,
            **{q: _vec(ref.values[q]) for q in QUANTITIES},
        },
    }
    if c.straight is not None:
        out.update(straight_json(c.straight))
    return out


def _needed_json(e: ElementsNeeded) -> dict[str, Any]:
    """One answer of ``elements_needed`` (or ``elements_useful_detail``) as JSON."""
    return {
        "n_elements": e.n_elements,
        "exact": e.exact,
        "extrapolated": e.extrapolated,
        "quantity": e.quantity,
        "predicted": e.predicted,
        "predicted_range": list(e.predicted_range) if e.predicted_range is not None else None,
        "error": _num(e.error) if e.error is not None else None,
        "exceeded_again_at": e.exceeded_again_at,
        "stays_below_from": e.stays_below_from,
        "checked": e.checked,
        "note": e.note,
    }


def straight_json(straight: StraightFloor) -> dict[str, Any]:
    """The keys a case with ``[tether]`` adds to ``convergence --json``: ``flexible`` (the shape,
    :func:`~.flexible_block.flexible_json`), ``straight_floor`` (the straight-segment error of each
    quantity and of 'all', [-]), ``elements_useful`` (per quantity the smallest N_E whose error
    against the straight reference is below its floor) and ``elements_useful_detail`` (how each
    was found, as ``elements_needed``); nulls where the shape did not converge."""
    from ..studies.straight_floor import FLOOR_QUANTITIES
    from .flexible_block import flexible_json

    return {
        "flexible": flexible_json(straight.shape),
        "straight_floor": {q: _num(straight.floor[q]) for q in FLOOR_QUANTITIES},
        "elements_useful": {q: straight.elements_useful(q) for q in FLOOR_QUANTITIES},
        "elements_useful_detail": {
            q: _needed_json(e) if (e := straight.useful[q]) is not None else None for q in FLOOR_QUANTITIES
        },
    }


def _answer(n: int | None, exact: bool) -> str:
    return "-" if n is None else (str(n) if exact else f"~{n}")


def straight_answer(need: ElementsNeeded, straight: StraightFloor) -> str | None:
    """The answer to a tolerance below the straight segment's floor, with the note that the
    straight segment itself is that far off ("1e-4 needs N_E = 59, but the straight segment is
    6.0e-3 off the flexible tether: N_E past 8 buys nothing"); ``None`` for a tolerance above it."""
    if not straight.below_floor(need):
        return None
    from ..studies.convergence import tolerance_key

    tol = tolerance_key(need.tolerance)
    head = (
        f"{tol} needs N_E = {_answer(need.n_elements, need.exact)}"
        if need.n_elements is not None
        else f"{tol} has no N_E"
    )
    which = "" if need.quantity == "all" else f" ({QUANTITY_LABELS[need.quantity]})"
    text = f"{head}, but the straight segment is {_e(straight.floor[need.quantity])} off the flexible tether{which}"
    useful = straight.useful[need.quantity]
    if useful is not None and useful.n_elements is not None:
        return text + f": N_E past {_answer(useful.n_elements, useful.exact)} buys nothing"
    return text + ": no N_E of 'multi' comes that close to the straight reference"


def straight_tables(case: Case, straight: StraightFloor, quantity: str) -> list[Any]:
    """The straight segment's floor of each quantity and the elements useful, a table with its
    notes; one line when the flexible tether's shape did not converge (no floor)."""
    from rich.table import Table
    from rich.text import Text

    from ..physics.models import QUANTITIES
    from .flexible_block import flexible_rows

    title = f"{shown(case.name)}: the straight segment against the flexible tether"
    if not straight.converged:
        return [
            Text(f"{title}: the shape did not converge"),
            Text(f"reason: {shown(straight.reason)}; no floor and no N_E useful are given"),
        ]
    table = Table(title=title, title_justify="left", min_width=min(len(title), 80))
    for col in ("quantity", "straight", "N_E useful", "error there", "how"):
        table.add_column(col, justify="left" if col in ("quantity", "how") else "right")
    for q in (*QUANTITIES, "all"):
        useful = straight.useful[q]
        n = None if useful is None else useful.n_elements
        table.add_row(
            QUANTITY_LABELS.get(q, "all (largest)"),
            _e(straight.floor[q]),
            _answer(n, useful.exact if useful is not None else True),
            _e(useful.error) if useful is not None and useful.error is not None else "-",
            useful.note if useful is not None else "-",
            style="bold" if q == quantity else None,
        )
    shape = dict(flexible_rows(straight.shape))
    notes = [
        "straight: the straight-segment error, the floor of that error: |P dF| / |D_ref| (upper, lower), "
        "|P (dF_u + dF_l)| / |D_ref| (total), |P (dF_u - dF_l)| / (2 |D_ref|) (moment), "
        "dF = F_flexible - F_straight, P normal to the chord",
        "N_E useful: the smallest N_E whose error against the straight reference is below the "
        "straight-segment error; refining past it buys nothing (docs/convergence.md)",
        "shape: "
        + ", ".join(
            f"{k} {shape[k]}" for k in ("tension at the upper node", "sag (largest distance from the chord)")
        )
        + f", estimated error {shape['estimated error of the shape']}",
    ]
    return [table, Text("\n".join(notes))]


def _e(x: float) -> str:
    return "undefined" if not math.isfinite(x) else f"{x:.2e}"


def convergence_tables(case: Case, c: Convergence) -> list[Any]:
    """Rich renderables: the sweep, the orders, the elements needed: tables, each with its notes."""
    from rich.table import Table
    from rich.text import Text

    from ..physics.models import QUANTITIES
    from ..studies.convergence import AT_FLOOR, NEAR_FLOOR, ROUNDOFF, SLOPE_SPREAD

    s, fit = c.sweep, c.fit
    sweep = Table(
        title=(
            f"{shown(case.name)}: error of 'multi' against the reference, by number of elements N_E "
            f"(rule '{c.rule}', epsilon = {c.epsilon:g}, L = {c.length:.6g} m)"
        ),
        title_justify="left",
    )
    for col in ("N_E", "model", *QUANTITY_LABELS.values(), "floor", "note"):
        sweep.add_column(col, justify="left" if col in ("model", "note") else "right")
    for i, n in enumerate(s.n_elements):
        floor = max(float(s.floor[q][i]) for q in QUANTITIES)
        sweep.add_row(
            str(int(n)),
            "split = single" if n == 1 else "multi",
            *(_e(float(s.error[q][i])) for q in QUANTITIES),
            f"{floor:.1e}" if math.isfinite(floor) else "-",
            STATUS_TEXT[str(s.status[i])],
        )
    sweep_notes = "\n".join(
        [
            "errors: |x - x_ref| / |D_ref| for the forces, |tau - tau_ref| / (|D_ref| L) for the moment",
            f"floor: smoothing bias of epsilon at that N_E + reference error estimate + round-off "
            f"({ROUNDOFF:g}); below it an error no longer measures the discretisation",
            f"near floor: an error < {NEAR_FLOOR:g} x its floor (excluded from the fit); "
            f"AT FLOOR: an error < {AT_FLOOR:g} x its floor",
        ]
        + ([UNDEFINED_NOTE] if (s.status == "undefined").any() else [])
    )

    title = f"{shown(case.name)}: order of convergence, observed (error ~ C N_E^-p) and predicted"
    orders = Table(title=title, title_justify="left", min_width=len(title))
    for col in ("quantity", "observed p", "predicted", "spread of local slopes", "Richardson - reference"):
        orders.add_column(col, justify="left" if col == "quantity" else "right")
    for q in QUANTITIES:
        p = fit.order[q]
        rich_diff = c.richardson.difference[q] if c.richardson is not None else math.nan
        orders.add_row(
            QUANTITY_LABELS[q],
            f"{p:.3f}" if math.isfinite(p) else "-",
            f"{c.predicted.value[q]:.3g}",
            f"{fit.slope_spread[q]:.3f}" if math.isfinite(fit.slope_spread[q]) else "-",
            _e(rich_diff) if c.richardson is not None else "-",
        )
    notes = [f"predicted: {c.predicted.cause}", f"fit range: {fit.reason}"]
    if not fit.stable and fit.fit_range is not None:
        if c.is_oscillating:
            notes.append("OSCILLATING: the local slopes go up and down; the order is uncertain")
        else:
            notes.append(
                f"the local slopes vary by more than {SLOPE_SPREAD:g}: one power law does not fit the "
                "whole range; compare the predicted order"
            )
    if c.richardson is not None:
        a, b = c.richardson.n_elements
        finest = max(float(s.error[q][int(list(s.n_elements).index(b))]) for q in QUANTITIES)
        worst = max(c.richardson.difference.values())
        notes.append(
            f"Richardson: extrapolated from N_E = {a} and {b} with each quantity's order; it differs "
            f"from the reference by at most {worst:.1e}, against an error of {finest:.1e} at N_E = {b}"
            + (" (a second opinion that confirms the reference)" if worst < 0.1 * finest else "")
        )
    else:
        notes.append("Richardson: not computed (no stable fit range)")
    order_notes = "\n".join(notes)

    needed, needed_notes = _needed_table(case, c)
    parts = [sweep, Text(sweep_notes), orders, Text(order_notes), needed, needed_notes]
    if c.straight is not None:
        parts += straight_tables(case, c.straight, c.quantity)
    return parts


def _needed_table(case: Case, c: Convergence) -> tuple[Any, Any]:
    """The elements needed for each tolerance, and its notes (with a flexible tether, the answer
    to each tolerance below the straight segment's floor)."""
    from rich.table import Table
    from rich.text import Text

    ref = c.reference
    which = "every error" if c.quantity == "all" else f"the error of {QUANTITY_LABELS[c.quantity]}"
    title = f"{shown(case.name)}: smallest N_E with {which} below the tolerance"
    needed = Table(title=title, title_justify="left", min_width=len(title))
    for col in ("tolerance", "N_E", "predicted (range)", "how"):
        needed.add_column(col, justify="left" if col == "how" else "right")
    for e in c.needed:
        answer = "-" if e.n_elements is None else (str(e.n_elements) if e.exact else f"~{e.n_elements}")
        pred = "-"
        if e.predicted is not None:
            pred = f"{e.predicted}"
            if e.predicted_range is not None:
                pred += f" ({e.predicted_range[0]}..{e.predicted_range[1]})"
        needed.add_row(f"{e.tolerance:g}", answer, pred, e.note)
    state = "converged" if ref.converged else "NOT CONVERGED"
    needed_notes = (
        f"reference: adaptive Gauss-Kronrod, error estimate {_e(ref.error_estimate)} (tolerance "
        f"{ref.tolerance:g}{', tightened for this sweep' if ref.tightened else ''}, {state}, "
        f"{ref.n_intervals} interval(s))"
    )
    needed_notes += (
        "\nN_E: evaluated, the smallest of its bracket; 'predicted': the error model's answer where the "
        "sweep does not reach the tolerance (then evaluated up to N_E = 262144)"
    )
    if any(not e.exact and e.n_elements is not None for e in c.needed):
        needed_notes += "\n'~': from the error model only, not evaluated"
    if c.straight is not None:
        answers = [line for e in c.needed if (line := straight_answer(e, c.straight)) is not None]
        needed_notes = "\n".join([needed_notes, *answers])
    return needed, Text(needed_notes)


class LazyProgress:
    """A rich progress bar on stderr that appears only once the sweep takes more than a moment."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.start = time.monotonic()
        self.done_before = 0
        self.bar: Any = None
        self.task: Any = None

    def callback(self, label: str) -> Any:
        def step(done: int, total: int) -> None:
            if self.bar is None and time.monotonic() - self.start > PROGRESS_DELAY:
                from rich.progress import Progress

                from .console import make_console

                self.bar = Progress(console=make_console(stderr=True), transient=True)
                self.bar.start()
                self.task = self.bar.add_task("sweep", total=self.total)
            if self.bar is not None:
                # rich's progress columns read their text as markup: the name escaped for it
                from rich.markup import escape

                text = escape(shown(label))
                self.bar.update(self.task, completed=self.done_before + done, description=text)
            if done == total:
                self.done_before += total

        return step

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()

    @classmethod
    @contextlib.contextmanager
    def shown(cls, total: int, enabled: bool) -> Iterator[Callable[[str], Progress] | None]:
        """``progress(case name)`` callbacks of a bar over ``total`` steps (``None`` unless
        ``enabled``); the bar is removed at the end of the block."""
        if not enabled:
            yield None
            return
        bar = cls(total)
        try:
            yield bar.callback
        finally:
            bar.close()


def reference_warnings(results: Sequence[tuple[Case, Convergence]], console: Any) -> None:
    """One line per case whose reference did not reach its tolerance."""
    for case, c in results:
        if not c.reference.converged:
            console.print(
                f"warning: {case.path}: the reference did not reach its tolerance "
                f"{c.reference.tolerance:g} (estimate {c.reference.error_estimate:.2e})"
            )


def present(
    results: Sequence[tuple[Case, Convergence]], warnings: Sequence[list[str]], as_json: bool
) -> None:
    """The JSON on stdout (one object, or a list for several cases) with ``as_json``, else the tables."""
    from .console import make_console

    if as_json:
        payload = [
            {**convergence_json(case, c), "warnings": w}
            for (case, c), w in zip(results, warnings, strict=True)
        ]
        emit_json(payload[0] if len(payload) == 1 else payload)
    else:
        out = make_console()
        for case, c in results:
            for k, part in enumerate(convergence_tables(case, c)):
                out.print(part)
                if k % 2:
                    out.print()
