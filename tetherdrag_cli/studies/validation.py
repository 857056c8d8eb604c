"""Scripted validation of case files: the runner behind ``tetherdrag validate``.

Every case file is one test suite, every check one test case (as in JUnit):

- ``check[RULE]``: the split rule passes ``tetherdrag check`` (:mod:`tetherdrag_cli.studies.checks`) on
  the case's ``N_E``-element drag: every criterion it promises within 1e-9. Run for the default
  rule ``equivalent``, and also for the case's ``[models] rule`` when that is another one.
- ``split-equals-single``: 'split' and 'single' give the same total and node forces to
  round-off (``ROUND_OFF`` times ``|D|``); with one element the moment arm is zero.
- ``reference``: the reference quadrature meets its tolerance: error estimate at most
  ``[validate] reference`` when given, else the default ``1e-13`` it was asked for.
- ``tolerance[multi]``, ``tolerance[split]`` (when ``[validate]`` has ``multi``, ``split``): the
  largest normalised error of the model against the reference, over the total, the upper and
  lower node forces and the moment, is at most the tolerance. ``split`` bounds 'split' and
  'single' both.
- ``flexible`` (a case with ``[tether]``): the flexible tether's shape is solved to its tolerance
  (:mod:`~tetherdrag_cli.physics.flexible`); the message gives the straight-segment error of each
  node. A shape that does not converge fails, with the solver's reason.
- ``tolerance[straight]`` (when ``[validate]`` has ``straight``, which needs ``[tether]``): the
  straight segment is within the tolerance of the flexible tether, the larger of the two nodes'
  straight-segment errors ``|P (F_flexible - F_straight)| / |D_ref|`` at most ``straight``.

A case file that cannot be read or validated (:class:`~tetherdrag_cli.errors.InputError`) is
one suite with one errored test case, ``load``; the other cases still run. Results are plain
dataclasses; :func:`report_json` turns them into JSON, and
:func:`tetherdrag_cli.io.junit.write_junit` formats them as JUnit XML and writes it atomically.

Examples
--------
>>> report = run_validation(["cases/note-worked-example.toml"])
>>> [(t.name, t.status) for t in report.cases[0].tests]  # doctest: +NORMALIZE_WHITESPACE
[('check[equivalent]', 'passed'), ('split-equals-single', 'passed'), ('reference', 'passed'),
 ('tolerance[multi]', 'passed'), ('tolerance[split]', 'passed')]
>>> report.exit_code
0
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, TetherDragError

# _Table: the validator of every other table of a case file, so that [validate] errors read alike.
from ..io.case import Case, _Table, load_case_file
from ..physics.finite import require_finite_evaluation
from ..physics.flexible import FlexibleResult, solve_shapes
from ..physics.models import QUANTITIES, Evaluation, evaluate_states
from ..physics.plausibility import input_warnings
from ..physics.reference import DEFAULT_RTOL
from ..physics.split import DEFAULT_RULE
from .checks import CRITERIA, RuleCheck, Tolerances, check_case

#: 'split' and 'single' must agree to this fraction of ``|D|``: they differ only by the
#: floating-point operations of the split rule on a zero moment (measured on 1500 random
#: states: exactly 0 for equivalent, lever and half, at most 2.9e-16 for document, which
#: rotates into the note's frame and back), so 1e-12 leaves a wide margin for round-off and
#: none for a real difference.
ROUND_OFF = 1e-12

#: Keys of ``[validate]`` and what they bound.
VALIDATE_KEYS = {
    "multi": "largest normalised error of 'multi' vs the reference",
    "split": "largest normalised error of 'split' and 'single' vs the reference",
    "reference": "largest acceptable error estimate of the reference",
    "straight": "largest straight-segment error against the flexible tether (needs [tether])",
}

PASSED, FAILED, ERROR = "passed", "failed", "error"


@dataclass(frozen=True)
class ValidateTolerances:
    """The ``[validate]`` table of a case [-]; ``None`` where a key is absent."""

    multi: float | None = None
    split: float | None = None
    reference: float | None = None
    straight: float | None = None


def validate_tolerances(case: Case) -> ValidateTolerances:
    """Validate ``case.extra["validate"]``: known keys, finite numbers > 0.

    Raises
    ------
    InputError
        Naming the file and ``[validate] KEY`` (unknown key, not a number, not finite, <= 0;
        ``straight`` in a case without ``[tether]``), or ``[validate]`` itself when it is not a
        table.
    """
    if "validate" not in case.extra:
        return ValidateTolerances()
    table = _Table(case.path, "validate", case.extra["validate"])
    table.seen.update(VALIDATE_KEYS)  # the keys it takes, for the suggestion on a misspelt one
    values = {
        key: table.number(key, math.inf, lambda x: x > 0.0, "> 0") if table.has(key) else None
        for key in VALIDATE_KEYS
    }
    table.finish()
    if values["straight"] is not None and case.tether is None:
        raise InputError(
            case.path, "[validate] straight", "needs a [tether] table (the flexible tether to compare with)"
        )
    return ValidateTolerances(**values)


@dataclass(frozen=True)
class TestResult:
    """One check of one case: a JUnit test case.

    Parameters
    ----------
    name : str
        ``check[RULE]``, ``split-equals-single``, ``reference``, ``tolerance[multi]``,
        ``tolerance[split]``, ``flexible``, ``tolerance[straight]``, or ``load`` for a case that
        could not be read.
    status : str
        'passed', 'failed' or 'error'.
    message : str
        What was compared, with the numbers.
    value : float or None
        The measured quantity (a residual, an error, an estimate) [-]; ``None`` if not computed.
    tolerance : float or None
        Its bound [-].
    seconds : float
        Wall time of the computation this check needed first [s].
    kind : str
        The class of the error of an errored check (``InputError``, ``FrameUndefinedError``);
        empty otherwise.
    """

    __test__ = False  # not a pytest class

    name: str
    status: str
    message: str
    value: float | None = None
    tolerance: float | None = None
    seconds: float = 0.0
    kind: str = ""


@dataclass(frozen=True)
class CaseResult:
    """The checks of one case file: a JUnit test suite.

    Parameters
    ----------
    path : str
        The case file.
    name : str
        The case's name (its file stem when it could not be read).
    tests : list of TestResult
        The checks run, in order.
    seconds : float
        Wall time of the whole case [s].
    warnings : list of str
        Implausible input and Reynolds numbers outside the correlation's range
        (:func:`~tetherdrag_cli.physics.plausibility.input_warnings`); they fail no check.
    tolerances : bool
        Whether the case has a ``[validate]`` table; without it only the built-in checks ran.
    files : tuple of str
        The other files the case read (its ``[wind] file``): inputs a report must not replace.
    """

    path: str
    name: str
    tests: list[TestResult]
    seconds: float
    warnings: list[str] = field(default_factory=list)
    tolerances: bool = True
    files: tuple[str, ...] = ()

    @property
    def note(self) -> str:
        """What the reader should know beyond the checks: a case without ``[validate]``."""
        if self.tolerances or any(t.name == "load" for t in self.tests):
            return ""
        flexible = ", flexible" if any(t.name == "flexible" for t in self.tests) else ""
        return f"no [validate] table: ran only the built-in checks (check, split-equals-single, reference{flexible})"

    @property
    def status(self) -> str:
        """'error' if any check errored, else 'failed' if any failed, else 'passed'."""
        statuses = {t.status for t in self.tests}
        return ERROR if ERROR in statuses else FAILED if FAILED in statuses else PASSED

    def count(self, status: str) -> int:
        """Number of checks with ``status``."""
        return sum(t.status == status for t in self.tests)


@dataclass(frozen=True)
class ValidationReport:
    """Every case run, in order, and the cases left unrun by ``fail_fast``."""

    cases: list[CaseResult]
    seconds: float
    not_run: list[str] = field(default_factory=list)

    def count(self, status: str) -> int:
        """Number of checks with ``status`` over all cases."""
        return sum(c.count(status) for c in self.cases)

    @property
    def n_tests(self) -> int:
        """Number of checks run."""
        return sum(len(c.tests) for c in self.cases)

    @property
    def exit_code(self) -> int:
        """2 if any input was bad (a check errored), else 1 if any check failed, else 0."""
        if self.count(ERROR):
            return 2
        return 1 if self.count(FAILED) else 0


#: Deepest folder searched below a folder given to ``validate`` [levels]; a deeper one is
#: reported (one line, exit code 2), not searched.
MAX_FOLDER_DEPTH = 32


def find_case_files(paths: Iterable[str]) -> tuple[list[str], dict[str, str]]:
    """Case files from ``paths``, and what could not be searched.

    Files are kept as given; folders are searched for ``*.toml`` without recursion (a folder
    1100 levels deep is no stack overflow): their contents sorted, names starting with a dot
    below the folder (``.venv``, ``.git``) skipped, links to folders followed. A file reached
    twice is kept once, at its first place. Every ``*.toml`` is kept whatever its kind (a FIFO,
    a socket, a device, a dangling link): reading it refuses it in one line, so nothing is
    skipped silently.

    Returns
    -------
    entries : list of str
        The paths to run, in order; a path that does not exist is kept as given, so that
        running it reports the problem.
    problems : dict of str to str
        Entries that are not case files, and why: a folder without case files, one that cannot
        be searched (unreadable; its name too long), one more than :data:`MAX_FOLDER_DEPTH`
        levels deep, a link back to a folder above it (a loop). Each is reported as an errored
        case, so ``validate`` never exits 0 on a folder it could not search whole.
    """
    entries: list[str] = []
    problems: dict[str, str] = {}
    seen: set[Path] = set()

    def add(p: Path, problem: str = "") -> None:
        key = Path(os.path.realpath(p)) if not problem else p  # a link loop stays itself
        if key not in seen:
            seen.add(key)
            entries.append(str(p))
            if problem:
                problems[str(p)] = problem

    for text in paths:
        p = Path(text)
        if not p.is_dir():
            add(p)
            continue
        found = _search_folder(p)
        if not found:
            add(p, "no case files (*.toml) found in this folder")
        for f, problem in found:
            add(f, problem)
    return entries, problems


def _search_folder(root: Path) -> list[tuple[Path, str]]:
    """``(path, problem)`` of every ``*.toml`` below ``root`` (problem empty) and of every folder
    that could not be searched, sorted by path; iterative, each folder searched once."""
    found: list[tuple[Path, str]] = []
    searched: set[tuple[int, int]] = set()
    stack: list[tuple[Path, int, frozenset[tuple[int, int]]]] = [(root, 0, frozenset())]
    while stack:
        folder, depth, above = stack.pop()
        try:
            info = folder.stat()
            identity = (info.st_dev, info.st_ino)
            if identity in above:
                found.append((folder, "a link to a folder above it (a loop): not searched again"))
                continue
            if identity in searched:  # reached again by another link: its files are listed
                continue
            searched.add(identity)
            if depth > MAX_FOLDER_DEPTH:
                found.append(
                    (folder, f"more than {MAX_FOLDER_DEPTH} levels of folders below {root}: not searched")
                )
                continue
            with os.scandir(folder) as listing:
                children = [e for e in listing if not e.name.startswith(".")]
        except OSError as exc:
            found.append((folder, f"cannot search this folder ({exc.strerror or exc})"))
            continue
        for entry in children:
            path = Path(entry.path)
            if _is_folder(entry):
                stack.append((path, depth + 1, above | {identity}))
            elif entry.name.endswith(".toml"):
                found.append((path, ""))
    return sorted(found)


def _is_folder(entry: os.DirEntry[str]) -> bool:
    """Whether a folder's entry is a folder (a link to one included); an entry that cannot be
    looked at is not, and is kept or left by its name."""
    try:
        return entry.is_dir()
    except OSError:
        return False


def collect_paths(paths: Iterable[str]) -> list[str]:
    """The entries of :func:`find_case_files`: case files, and the paths that are not."""
    return find_case_files(paths)[0]


def _g(x: float) -> str:
    return f"{x:.3g}"


def _e(x: float) -> str:
    return "undefined" if not math.isfinite(x) else f"{x:.2e}"


def _rule_test(check: RuleCheck, n_elements: int, seconds: float) -> TestResult:
    """The ``check[RULE]`` test of one rule's check (state 0)."""
    tol = check.tolerances
    name = f"check[{check.rule}]"
    status = check.status(0)
    promised = [c for c in CRITERIA if c in check.promises]
    if status == "undefined":
        return TestResult(
            name, FAILED, f"rule '{check.rule}' is undefined here: {check.reason(0)}", seconds=seconds
        )
    parts = ", ".join(f"{c} {_e(float(check.residual(c)[0]))}" for c in promised)
    tols = ", ".join(f"{c} {_g(tol.get(c))}" for c in promised)
    power = f"power {_e(float(check.power_residual[0]))} (not promised)"
    worst = max(promised, key=lambda c: float(check.residual(c)[0]) / tol.get(c))
    value = float(check.residual(worst)[0])
    if status == "pass":
        message = (
            f"rule '{check.rule}' (N_E = {n_elements}) meets what it promises: {parts} "
            f"(tolerances {tols}); {power}"
        )
        return TestResult(name, PASSED, message, value, tol.get(worst), seconds)
    failed = check.failed(0)
    what = "; ".join(f"{c} residual {_e(float(check.residual(c)[0]))} > {_g(tol.get(c))}" for c in failed)
    message = f"rule '{check.rule}' (N_E = {n_elements}) fails: {what} (residuals: {parts}; {power})"
    first = failed[0]
    return TestResult(name, FAILED, message, float(check.residual(first)[0]), tol.get(first), seconds)


def _split_single_test(ev: Evaluation) -> TestResult:
    split, single = ev.models["split"].forces, ev.models["single"].forces
    scale = float(np.linalg.norm(split.total[0]))
    diffs = {
        q: float(np.linalg.norm(split.get(q)[0] - single.get(q)[0])) for q in ("total", "upper", "lower")
    }
    worst = max(diffs, key=lambda q: diffs[q])
    if scale > 0.0:
        value = diffs[worst] / scale
    else:
        value = 0.0 if diffs[worst] == 0.0 else math.inf
    rule = ev.models["single"].rule
    text = (
        f"'split' vs 'single' (rule '{rule}'): largest |difference| / |D| = {_e(value)} ({worst}); "
        f"round-off tolerance {_g(ROUND_OFF)}"
    )
    status = PASSED if value <= ROUND_OFF else FAILED
    return TestResult("split-equals-single", status, text, value, ROUND_OFF)


def _reference_test(ev: Evaluation, bound: float | None, seconds: float) -> TestResult:
    ref = ev.reference
    assert ref is not None
    estimate = float(ref.error_estimate[0])
    tolerance = bound if bound is not None else ref.tolerance
    source = "[validate] reference" if bound is not None else "the default tolerance"
    status = PASSED if estimate <= tolerance else FAILED
    relation = "<=" if status == PASSED else ">"
    text = (
        f"reference error estimate {_e(estimate)} {relation} {_g(tolerance)} ({source}); "
        f"quadrature tolerance {_g(ref.tolerance)}, {int(ref.n_intervals[0])} interval(s)"
    )
    return TestResult("reference", status, text, estimate, tolerance, seconds)


def _tolerance_test(ev: Evaluation, key: str, models: tuple[str, ...], bound: float) -> TestResult:
    name = f"tolerance[{key}]"
    worst_value, worst_where = -1.0, ""
    details = []
    for model in models:
        result = ev.models[model]
        assert result.error is not None
        errors = {q: float(result.error[q][0]) for q in QUANTITIES}
        if not all(math.isfinite(v) for v in errors.values()):
            text = f"'{model}': the errors are undefined (|D_ref| = 0), so [validate] {key} cannot be checked"
            return TestResult(name, FAILED, text, None, bound)
        q = max(errors, key=lambda k: errors[k])
        if errors[q] > worst_value:
            worst_value, worst_where = errors[q], f"{model} {q}"
        listed = ", ".join(f"{k} {_e(v)}" for k, v in errors.items())
        details.append(f"'{model}' (N_E = {result.n_elements}, rule '{result.rule}'): {listed}")
    status = PASSED if worst_value <= bound else FAILED
    relation = "<=" if status == PASSED else ">"
    text = (
        f"largest normalised error {_e(worst_value)} ({worst_where}) {relation} {_g(bound)} "
        f"([validate] {key}); " + "; ".join(details)
    )
    return TestResult(name, status, text, worst_value, bound)


def _flexible_test(shape: FlexibleResult, seconds: float) -> TestResult:
    """The ``flexible`` test: the shape solved, with the straight-segment errors in its message."""
    if not shape.converged[0]:
        text = f"the flexible tether's shape did not converge: {shape.reason[0]}"
        return TestResult("flexible", FAILED, text, None, shape.tolerance, seconds)
    estimate = float(shape.estimate[0])
    text = (
        f"flexible tether solved: tension {float(shape.tension_upper[0]):.6g} N at the upper node, "
        f"{float(shape.tension_lower[0]):.6g} N at the lower, length {float(shape.length[0]):.6g} m, "
        f"sag {_g(float(shape.sag[0]))} m, estimated error {_e(estimate)} (tolerance {_g(shape.tolerance)}); "
        f"straight-segment error: upper {_e(float(shape.straight_error_upper[0]))}, "
        f"lower {_e(float(shape.straight_error_lower[0]))}"
    )
    return TestResult("flexible", PASSED, text, estimate, shape.tolerance, seconds)


def _straight_test(shape: FlexibleResult, bound: float) -> TestResult:
    """The ``tolerance[straight]`` test: the larger node's straight-segment error at most ``bound``."""
    name = "tolerance[straight]"
    if not shape.converged[0]:
        text = "the flexible tether's shape did not converge, so [validate] straight cannot be checked"
        return TestResult(name, FAILED, text, None, bound)
    upper, lower = float(shape.straight_error_upper[0]), float(shape.straight_error_lower[0])
    if not (math.isfinite(upper) and math.isfinite(lower)):
        text = "the straight-segment errors are undefined (|D_ref| = 0), so [validate] straight cannot be checked"
        return TestResult(name, FAILED, text, None, bound)
    worst, where = max((upper, "upper"), (lower, "lower"))
    status = PASSED if worst <= bound else FAILED
    relation = "<=" if status == PASSED else ">"
    text = (
        f"largest straight-segment error {_e(worst)} ({where} node) {relation} {_g(bound)} ([validate] "
        f"straight); upper {_e(upper)}, lower {_e(lower)}, of |D_ref|, normal to the chord"
    )
    return TestResult(name, status, text, worst, bound)


def _flexible_tests(case: Case, bounds: ValidateTolerances) -> list[Callable[[], TestResult]]:
    """The checks of a case's flexible tether (none without ``[tether]``), the shape solved once
    by the first; a shape the solver refuses is an errored check."""
    if case.tether is None:
        return []
    assert case.states is not None
    solved: list[FlexibleResult] = []
    states, tether = case.states, case.tether

    def flexible() -> TestResult:
        t0 = time.perf_counter()
        try:
            solved.append(solve_shapes(states, case.environment, tether, case.epsilon))
        except TetherDragError as exc:
            message = f"{case.path}: cannot solve the flexible tether: {exc}"
            return TestResult("flexible", ERROR, message, kind=type(exc).__name__)
        return _flexible_test(solved[0], time.perf_counter() - t0)

    planned = [flexible]
    if bounds.straight is not None:
        straight = bounds.straight

        def within() -> TestResult:
            if not solved:
                return TestResult(
                    "tolerance[straight]", ERROR, f"{case.path}: no flexible tether to compare with"
                )
            return _straight_test(solved[0], straight)

        planned.append(within)
    return planned


def _model_test_names(case: Case, bounds: ValidateTolerances) -> list[str]:
    """The checks that need the models evaluated (errored together when they cannot be)."""
    names = ["split-equals-single", "reference"]
    names += [f"tolerance[{k}]" for k in ("multi", "split") if getattr(bounds, k) is not None]
    names += ["flexible"] if case.tether is not None else []
    return names + (["tolerance[straight]"] if bounds.straight is not None else [])


def run_case(
    path: str, stop: Callable[[TestResult], bool] = lambda t: False, quadrature: str | None = None
) -> CaseResult:
    """Run every check of one case file.

    Parameters
    ----------
    path : str
        A case file.
    stop : callable
        Called with each result; when it returns True the remaining checks are not run
        (``--fail-fast``).
    quadrature : str, optional
        Quadrature rule of 'multi', overriding the case's ``[models] quadrature``.

    Returns
    -------
    CaseResult
        With a single errored ``load`` test when the file is not a valid case.
    """
    start = time.perf_counter()
    tests: list[TestResult] = []

    warnings: list[str] = []
    has_table = True
    files: tuple[str, ...] = ()

    def done(name: str) -> CaseResult:
        return CaseResult(path, name, tests, time.perf_counter() - start, warnings, has_table, files)

    def add(test: TestResult) -> bool:
        tests.append(test)
        return stop(test)

    try:
        case = load_case_file(path)
        files = case.files
        bounds = validate_tolerances(case)
    except InputError as exc:
        tests.append(
            TestResult("load", ERROR, str(exc), seconds=time.perf_counter() - start, kind="InputError")
        )
        return done(Path(path).stem)
    has_table = "validate" in case.extra

    t0 = time.perf_counter()
    if quadrature is not None:
        case = dataclasses.replace(case, quadrature=quadrature)
    try:
        checked = check_case(case, tolerances=Tolerances())
    except InputError as exc:  # a non-finite drag: nothing can be checked
        tests.append(TestResult("load", ERROR, str(exc), seconds=time.perf_counter() - t0, kind="InputError"))
        return done(case.name)
    seconds = time.perf_counter() - t0
    for rule in [DEFAULT_RULE] + ([case.rule] if case.rule != DEFAULT_RULE else []):
        if add(_rule_test(checked.rules[rule], checked.n_elements, seconds)):
            return done(case.name)
        seconds = 0.0  # the check of every rule was computed at once, timed with the first

    t0 = time.perf_counter()
    rtol = DEFAULT_RTOL if bounds.reference is None else min(DEFAULT_RTOL, bounds.reference)
    assert case.states is not None
    try:
        ev = evaluate_states(
            case.states,
            case.environment,
            case.n_elements,
            case.epsilon,
            case.rule,
            rtol=rtol,
            quadrature=case.quadrature,
        )
        require_finite_evaluation(ev, path)
    except TetherDragError as exc:
        # e.g. [models] rule = "document" on a tether parallel to y: the models cannot be run.
        for name in _model_test_names(case, bounds):
            message = f"{path}: cannot evaluate the models: {exc}"
            if add(TestResult(name, ERROR, message, kind=type(exc).__name__)):
                break
        return done(case.name)
    seconds = time.perf_counter() - t0
    warnings.extend(input_warnings(case.states, case.environment, ev))

    planned: list[Callable[[], TestResult]] = [
        lambda: _split_single_test(ev),
        lambda: _reference_test(ev, bounds.reference, seconds),
    ]
    if bounds.multi is not None:
        multi = bounds.multi
        planned.append(lambda: _tolerance_test(ev, "multi", ("multi",), multi))
    if bounds.split is not None:
        split = bounds.split
        planned.append(lambda: _tolerance_test(ev, "split", ("split", "single"), split))
    planned += _flexible_tests(case, bounds)
    for make in planned:
        if add(make()):
            break
    return done(case.name)


def run_validation(
    paths: Iterable[str],
    fail_fast: bool = False,
    progress: Callable[[CaseResult], None] | None = None,
    quadrature: str | None = None,
) -> ValidationReport:
    """Run every case under ``paths`` (files, or folders searched for ``*.toml``).

    Parameters
    ----------
    paths : iterable of str
        Case files and folders.
    fail_fast : bool
        Stop at the first check that fails or errors; the cases not reached are listed in
        ``not_run``.
    progress : callable, optional
        Called with each case's result as soon as it is done.
    quadrature : str, optional
        Quadrature rule of 'multi' for every case, overriding ``[models] quadrature``.

    Examples
    --------
    >>> report = run_validation(["cases/note-worked-example.toml"])
    >>> report.exit_code, report.n_tests == report.count("passed")
    (0, True)
    """
    start = time.perf_counter()
    files, problems = find_case_files(paths)
    results: list[CaseResult] = []

    def stop(test: TestResult) -> bool:
        return fail_fast and test.status != PASSED

    for k, path in enumerate(files):
        p = Path(path)
        if path in problems:
            test = TestResult("load", ERROR, str(InputError(path, "", problems[path])), kind="InputError")
            result = CaseResult(path, p.name or path, [test], 0.0)
        else:
            result = run_case(path, stop, quadrature)
        results.append(result)
        if progress is not None:
            progress(result)
        if fail_fast and result.status != PASSED:
            return ValidationReport(results, time.perf_counter() - start, files[k + 1 :])
    return ValidationReport(results, time.perf_counter() - start)


def _num(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


def report_json(report: ValidationReport) -> dict[str, Any]:
    """The JSON object of ``validate --json``."""
    cases = report.cases
    return {
        "exit_code": report.exit_code,
        "seconds": report.seconds,
        "tests": {
            "total": report.n_tests,
            "passed": report.count(PASSED),
            "failed": report.count(FAILED),
            "errored": report.count(ERROR),
        },
        "cases": {
            "total": len(cases),
            "passed": sum(c.status == PASSED for c in cases),
            "failed": sum(c.status == FAILED for c in cases),
            "errored": sum(c.status == ERROR for c in cases),
        },
        "not_run": list(report.not_run),
        "results": [
            {
                "path": c.path,
                "case": c.name,
                "status": c.status,
                "seconds": c.seconds,
                "validate_table": c.tolerances,
                "note": c.note or None,
                "warnings": list(c.warnings),
                "tests": [
                    {
                        "name": t.name,
                        "status": t.status,
                        "message": t.message,
                        "value": _num(t.value),
                        "tolerance": _num(t.tolerance),
                        "seconds": t.seconds,
                        **({"error_type": t.kind} if t.kind else {}),
                    }
                    for t in c.tests
                ],
            }
            for c in cases
        ],
    }
