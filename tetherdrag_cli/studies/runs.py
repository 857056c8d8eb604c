"""What the commands run: one entry per command whose work is more than one study.

Each function takes what the command's options say and returns plain results; no printing, no
files written. The commands (:mod:`tetherdrag_cli.commands`) present them.

- :func:`convergence_cases`: ``tetherdrag convergence``, the sweep of every case.
- :func:`load_trajectory` and :func:`run_trajectory`: ``tetherdrag trajectory``, the inputs read
  (so that the command can check its outputs against them before any computation), then every
  segment analysed, the quadrature rules compared, awebox's own models audited.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.awebox_csv import Trajectory, read_awebox_csv
from ..io.case import Case, load_case_file
from ..physics.plausibility import input_warnings
from .audit import TrajectoryAudit, audit_trajectory
from .convergence import Convergence, Progress, convergence_case
from .quadratures import COMPARISON_ELEMENTS, OrbitQuadratures, orbit_quadratures
from .trajectory import FlexibleOrbit, SegmentAnalysis, analyse_flexible, analyse_trajectory, require_tension


def convergence_cases(
    cases: Sequence[Case],
    elements: Sequence[int],
    rule: str | None,
    tolerances: Sequence[float],
    quantity: str = "all",
    quadrature: str | None = None,
    progress: Callable[[str], Progress] | None = None,
) -> list[tuple[Case, Convergence]]:
    """:func:`~tetherdrag_cli.studies.convergence.convergence_case` on every case, in order.

    Parameters
    ----------
    cases : sequence of Case
        The cases, each with a ``[segment]``.
    elements : sequence of int
        The N_E of the sweep.
    rule, quadrature : str, optional
        Split and quadrature rule of 'multi' (default: each case's).
    tolerances : sequence of float
        Tolerances of the N_E-needed answer [-].
    quantity : str
        The error the tolerances apply to ('all': the largest of the four).
    progress : callable, optional
        ``progress(case name)`` gives the progress callback of that case's sweep.
    """
    return [
        (
            case,
            convergence_case(
                case,
                elements,
                rule,
                tolerances,
                progress=progress(case.name) if progress is not None else None,
                quantity=quantity,
                quadrature=quadrature,
            ),
        )
        for case in cases
    ]


def companion_path(export: str, given: str | None) -> str | None:
    """The CSV of awebox's tether-drag outputs: ``given``, else EXPORT's stem +
    ``-tether-drag.csv`` beside it when that file exists, else ``None``."""
    if given:
        return given
    p = Path(export)
    guess = p.with_name(p.stem + "-tether-drag.csv")
    return str(guess) if guess.exists() else None


def load_trajectory(
    export: str, template: str, awebox_outputs: str | None = None, quadrature: str | None = None
) -> tuple[Trajectory, Case, str | None]:
    """The inputs of ``trajectory``: the export, the template case and the companion file read.

    Parameters
    ----------
    export : str
        An awebox ``trial.write_to_csv`` export.
    template : str
        The template case (wind, air, drag, models; no ``[segment]`` needed).
    awebox_outputs : str, optional
        The CSV of awebox's tether-drag outputs (default: :func:`companion_path`).
    quadrature : str, optional
        Quadrature rule of 'multi', overriding the template's.

    Returns
    -------
    (Trajectory, Case, str or None)
        The trajectory, the template and the companion file read (``None`` if none).

    Raises
    ------
    InputError
        Besides the readers' errors: a template with ``[tether]`` on an export without the main
        tether's multiplier, or with a slack tether
        (:func:`~tetherdrag_cli.studies.trajectory.require_tension`), before any computation.
    """
    case = load_case_file(template, require_segment=False)
    if quadrature is not None:
        case = dataclasses.replace(case, quadrature=quadrature)
    companion = companion_path(export, awebox_outputs)
    trajectory = read_awebox_csv(export, companion)
    require_tension(trajectory, case)
    return trajectory, case, companion


@dataclass(frozen=True)
class TrajectoryRun:
    """Everything ``tetherdrag trajectory`` reports.

    Parameters
    ----------
    trajectory : Trajectory
        The export.
    case : Case
        The template.
    analyses : list of SegmentAnalysis
        One per segment (:func:`~tetherdrag_cli.studies.trajectory.analyse_trajectory`).
    orbits : dict of str to OrbitQuadratures
        Per segment name, the cheapest fixed quadrature rule for the whole orbit (empty unless
        several rules were compared).
    warnings : list of str
        Implausible states and Reynolds numbers outside the correlation, per segment over the
        orbit (``"segment ID: ..."``).
    audit : TrajectoryAudit
        awebox's own tether models of the export, reproduced and judged.
    flexible : FlexibleOrbit or None
        With ``[tether]`` in the template: the flexible main tether at every instant
        (:func:`~tetherdrag_cli.studies.trajectory.analyse_flexible`).
    """

    trajectory: Trajectory
    case: Case
    analyses: list[SegmentAnalysis]
    orbits: dict[str, OrbitQuadratures]
    warnings: list[str]
    audit: TrajectoryAudit
    flexible: FlexibleOrbit | None = None


def run_trajectory(
    trajectory: Trajectory,
    case: Case,
    elements: int | None = None,
    rule: str | None = None,
    sweep: Sequence[int] = (),
    tolerances: Sequence[float] = (),
    quantities: Sequence[str] = (),
    quadratures: Sequence[str] = (),
) -> TrajectoryRun:
    """Analyse every segment, compare ``quadratures`` when more than one, audit awebox's models,
    and with ``[tether]`` solve the flexible main tether at every instant.

    ``elements``, ``rule``, ``sweep``, ``tolerances`` and ``quantities`` as in
    :func:`~tetherdrag_cli.studies.trajectory.analyse_trajectory`; ``quadratures``: the rules
    to compare over the orbit (over ``sweep``, default
    :data:`~tetherdrag_cli.studies.quadratures.COMPARISON_ELEMENTS`), the first being the one
    ``case`` evaluates.
    """
    analyses = analyse_trajectory(trajectory, case, elements, rule, sweep, tolerances, quantities=quantities)
    orbits = {}
    if len(quadratures) > 1:
        for a in analyses:
            ev = a.evaluation
            assert ev.reference_forces is not None  # analyse_trajectory computes the reference
            orbits[a.segment.name] = orbit_quadratures(
                trajectory.states(a.segment),
                case.environment,
                ev.reference_forces,
                case.epsilon,
                ev.rule,
                quadratures,
                sweep or COMPARISON_ELEMENTS,
                tolerances,
            )
    warnings = [
        f"segment {a.segment.name}: {m}"
        for a in analyses
        for m in input_warnings(a.evaluation.states, case.environment, a.evaluation)
    ]
    refs = [a.evaluation.reference.load for a in analyses if a.evaluation.reference is not None]
    audit = audit_trajectory(trajectory, case, refs if len(refs) == len(analyses) else None)
    flexible = analyse_flexible(trajectory, case)
    if flexible is not None and not flexible.converged.all():
        missed = np.flatnonzero(~flexible.converged)
        warnings.append(
            f"segment {flexible.segment.name}: the flexible tether did not converge at {missed.size} of "
            f"{len(trajectory.time)} instants (first t = {trajectory.time[missed[0]]:.6g} s: "
            f"{flexible.result.reason[int(missed[0])] or 'no reason given'}); left out of its largest and mean errors"
        )
    return TrajectoryRun(trajectory, case, analyses, orbits, warnings, audit, flexible)


__all__ = [
    "TrajectoryRun",
    "companion_path",
    "convergence_cases",
    "load_trajectory",
    "run_trajectory",
]
