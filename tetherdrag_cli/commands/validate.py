"""``tetherdrag validate``: run the checks and the ``[validate]`` tolerances of case files."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import click

from .interrupts import interruptible
from .options import (
    emit_json,
    handle_input_errors,
    json_option,
    print_warnings,
    quadrature_option,
    strict_option,
)

if TYPE_CHECKING:
    from ..studies.validation import ValidationReport

#: How many of the slowest cases the summary lists.
SLOWEST = 3


def summary_table(report: ValidationReport) -> Any:
    """A rich table: one row per case, with its counts, time and status."""
    from rich.table import Table

    from .console import shown

    table = Table(title="tetherdrag validate", title_justify="left")
    for col, justify in (
        ("case file", "left"),
        ("tests", "right"),
        ("passed", "right"),
        ("failed", "right"),
        ("errored", "right"),
        ("time (s)", "right"),
        ("status", "left"),
    ):
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    for case in report.cases:
        table.add_row(
            shown(case.path),
            str(len(case.tests)),
            str(case.count("passed")),
            str(case.count("failed")),
            str(case.count("error")),
            f"{case.seconds:.3f}",
            case.status.upper(),
        )
    return table


def _print_summary(report: ValidationReport) -> None:
    from .console import make_console, say

    out = make_console()
    out.print(summary_table(report))
    problems = [(c, t) for c in report.cases for t in c.tests if t.status != "passed"]
    if problems:
        out.print()
        for case, test in problems:
            say(out, f"{test.status.upper()} {case.path} {test.name}: {test.message}")
    # The straight segment against the flexible tether of every case with [tether] that solved.
    shapes = [(c, t) for c in report.cases for t in c.tests if t.name == "flexible" and t.status == "passed"]
    if shapes:
        out.print()
        for case, test in shapes:
            say(out, f"flexible {case.path}: {test.message}")
    notes = [c for c in report.cases if c.note]
    if notes:
        out.print()
        for case in notes:
            say(out, f"note: {case.path}: {case.note}")
    out.print()
    slowest = sorted(report.cases, key=lambda c: c.seconds, reverse=True)[:SLOWEST]
    say(out, "slowest cases: " + ", ".join(f"{c.path} {c.seconds:.3f} s" for c in slowest))
    if report.not_run:
        out.print(f"--fail-fast: stopped; {len(report.not_run)} case file(s) not run")
    out.print(
        f"{report.count('passed')} passed, {report.count('failed')} failed, "
        f"{report.count('error')} errored ({report.n_tests} tests in {len(report.cases)} case files) "
        f"in {report.seconds:.2f} s"
    )


@click.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option(
    "--junit",
    "junit",
    metavar="FILE",
    type=click.Path(),
    default=None,
    help="Write a JUnit XML report to FILE (one testsuite per case file, one testcase per check).",
)
@json_option("Print a JSON summary on stdout and nothing else.")
@click.option("--fail-fast", is_flag=True, help="Stop at the first check that fails or errors.")
@quadrature_option("Quadrature rule of 'multi' for every case, overriding [models] quadrature.")
@strict_option()
@interruptible
@handle_input_errors
def validate(
    paths: tuple[str, ...],
    junit: str | None,
    as_json: bool,
    fail_fast: bool,
    quadrature: tuple[str, ...] | None,
    strict: bool,
) -> None:
    """Run the checks and the [validate] tolerances of case files.

    PATH is a case file or a folder, searched recursively for *.toml. Every case gets the
    built-in checks (the default split rule passes `tetherdrag check`; 'split' equals 'single'
    to round-off; the reference meets its tolerance) and the tolerances of its [validate]
    table (multi, split, reference, straight); a case with [tether] also checks that its shape
    solves. A case without [validate] is noted as having run only the
    built-in checks. A bad case file is reported as errored (one line on
    stderr) and the other cases still run. Exit code 0 when every check passes, 1 when any
    fails, 2 when an input is bad.

    \b
    Example:
      tetherdrag validate cases/
      tetherdrag validate cases/ --junit report.xml
      tetherdrag validate cases/crosswind-main-tether.toml --json
    """
    from ..io.junit import write_junit
    from ..io.outputs import Transaction, check_output, refuse_aliases
    from ..studies.validation import collect_paths, report_json, run_validation
    from .console import make_console, say

    err = make_console(stderr=True)
    if junit is not None:  # checked before any case runs
        check_output(junit, "--junit")
        refuse_aliases([("--junit", junit)], [("PATH", p) for p in (*paths, *collect_paths(paths))])

    def progress(case: Any) -> None:
        # One line per bad case file, naming the file and the key (the first error says it all).
        errors = [t for t in case.tests if t.status == "error"]
        if errors:
            say(err, f"Error: {errors[0].message}")
        print_warnings(case.path, case.warnings)

    quad = quadrature[0] if quadrature else None
    report = run_validation(paths, fail_fast=fail_fast, progress=progress, quadrature=quad)
    if junit is not None:  # and the files the cases referred to (a [wind] file)
        refuse_aliases(
            [("--junit", junit)], [(f"[wind] file of {c.path}", f) for c in report.cases for f in c.files]
        )
    # The report goes to a temporary file first, renamed into place after the summary is
    # printed, so an interrupt or a failure leaves no report.
    with Transaction() as tx:
        if junit is not None:
            write_junit(report, junit, tx)
        if as_json:
            emit_json(report_json(report))
        else:
            _print_summary(report)
    if junit is not None:
        say(err, f"wrote {junit}")
    n_warnings = sum(len(c.warnings) for c in report.cases)
    if strict and n_warnings and report.exit_code != 2:
        err.print(f"Error: --strict: {n_warnings} warning(s), exit code 2")
        click.get_current_context().exit(2)
    click.get_current_context().exit(report.exit_code)
