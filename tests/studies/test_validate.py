"""``tetherdrag validate``: collecting cases, the checks, exit codes, JSON, and JUnit XML.

The cases are built from the note's worked example, whose errors are known exactly
(docs/theory.md and the comment of cases/note-worked-example.toml): with N_E = 4 the largest
normalised error of 'multi' is 3/128 = 0.0234 (upper node), that of 'split' is 3/8 (upper node).
So ``multi = 0.025`` passes and ``multi = 0.02`` fails.
"""

from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import CASES, run

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.io.junit import write_junit
from tetherdrag_cli.studies.validation import (
    ValidateTolerances,
    collect_paths,
    run_validation,
    validate_tolerances,
)

EXAMPLE = (CASES / "note-worked-example.toml").read_text()
PASSING = EXAMPLE.replace('name = "note-worked-example"', 'name = "passing"')
FAILING = EXAMPLE.replace('name = "note-worked-example"', 'name = "failing"').replace(
    "multi = 0.025", "multi = 0.02"
)
BAD = EXAMPLE.replace("split = 0.4 ", "spilt = 0.4 ")
N_BUILT_IN = 3  # check[equivalent], split-equals-single, reference


def _errors(stderr: str) -> list[str]:
    """The lines of stderr besides the warnings (the worked example warns: d = 1 m, rho = 2 kg/m^3)."""
    return [line for line in stderr.strip().splitlines() if not line.startswith("warning:")]


def write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


@pytest.fixture
def mixed(tmp_path: Path) -> Path:
    """A folder with a failing, a passing and a bad case, one of them in a sub-folder."""
    folder = tmp_path / "cases"
    write(folder, "a-failing.toml", FAILING)
    write(folder / "sub", "b-passing.toml", PASSING)
    write(folder, "c-bad.toml", BAD)
    write(folder / ".hidden", "ignored.toml", "not toml at all")
    write(folder, "notes.txt", "not a case")
    return folder


def test_shipped_cases_pass() -> None:
    # What `make validate` runs: every shipped case meets its tolerances.
    result = run("validate", str(CASES), "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["cases"]["total"] == len(list(CASES.glob("*.toml"))) >= 4
    assert data["tests"]["failed"] == data["tests"]["errored"] == 0


def test_collect_paths(mixed: Path) -> None:
    files = collect_paths([str(mixed), str(mixed / "c-bad.toml"), str(mixed / "missing.toml")])
    names = [Path(f).name for f in files]
    # sorted, recursive, hidden folders skipped, c-bad.toml once, a missing path kept as given
    assert names == ["a-failing.toml", "c-bad.toml", "b-passing.toml", "missing.toml"]


def test_validate_tolerances() -> None:
    case = load_case(CASES / "note-worked-example.toml")
    assert validate_tolerances(case) == ValidateTolerances(multi=0.025, split=0.4, reference=None)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"mutli": 1e-3}, "[validate] mutli: unknown key"),
        ({"multi": "1e-3"}, "[validate] multi: must be a number"),
        ({"multi": True}, "[validate] multi: must be a number"),
        ({"split": 0.0}, "[validate] split: must be > 0"),
        ({"reference": -1e-10}, "[validate] reference: must be > 0"),
        ({"multi": float("inf")}, "[validate] multi: must be finite"),
        (3, "[validate]: must be a table"),
    ],
)
def test_validate_table_errors(table: object, message: str) -> None:
    case = load_case(CASES / "note-worked-example.toml")
    bad = dataclasses.replace(case, extra={"validate": table})
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace("]", r"\]")):
        validate_tolerances(bad)


def test_one_test_per_check_with_numbers(tmp_path: Path) -> None:
    report = run_validation([str(write(tmp_path, "f.toml", FAILING))])
    (case,) = report.cases
    names = [t.name for t in case.tests]
    assert names == [
        "check[equivalent]",
        "split-equals-single",
        "reference",
        "tolerance[multi]",
        "tolerance[split]",
    ]
    multi = case.tests[3]
    assert multi.status == "failed" and multi.tolerance == 0.02
    assert multi.value == pytest.approx(3 / 128, rel=1e-12)
    assert "2.34e-02" in multi.message and "0.02" in multi.message and "upper" in multi.message
    assert report.exit_code == 1


def test_case_rule_is_checked_too(tmp_path: Path) -> None:
    # [models] rule = "document": the default rule passes, eq. (14) verbatim fails the moment
    # (5 sqrt(2)/21 = 0.337 on this case, tests/studies/test_checks.py).
    text = PASSING.replace("elements = 4", 'elements = 4\nrule = "document"')
    report = run_validation([str(write(tmp_path, "d.toml", text))])
    tests = {t.name: t for t in report.cases[0].tests}
    assert tests["check[equivalent]"].status == "passed"
    assert tests["check[document]"].status == "failed"
    assert "moment residual 3.37e-01 > 1e-09" in tests["check[document]"].message
    assert tests["split-equals-single"].status == "passed"  # tau = 0 with one element


def test_reference_tolerance(tmp_path: Path) -> None:
    base = PASSING.replace("split = 0.4 ", "split = 0.4\nreference = X ")
    # 1e-10 is far above the estimate of this case (1.7e-16, one interval: the integrand is a
    # polynomial); 1e-18 is below the round-off of any sum of doubles of this size (~1e-16).
    ok = run_validation([str(write(tmp_path, "ok.toml", base.replace("X", "1e-10")))])
    low = run_validation([str(write(tmp_path, "low.toml", base.replace("X", "1e-18")))])
    ok_ref = next(t for t in ok.cases[0].tests if t.name == "reference")
    low_ref = next(t for t in low.cases[0].tests if t.name == "reference")
    assert (
        ok_ref.status == "passed" and ok_ref.tolerance == 1e-10 and "[validate] reference" in ok_ref.message
    )
    assert low_ref.status == "failed" and low_ref.tolerance == 1e-18


def test_folder_with_failing_passing_and_bad_case(mixed: Path, tmp_path: Path) -> None:
    junit = tmp_path / "out" / "report.xml"
    result = run("validate", str(mixed), "--junit", str(junit), "--json")
    # A bad input makes the exit code 2, and the other cases are still run and reported.
    assert result.exit_code == 2, result.output
    data = json.loads(result.stdout)
    statuses = {Path(r["path"]).name: r["status"] for r in data["results"]}
    assert statuses == {"a-failing.toml": "failed", "b-passing.toml": "passed", "c-bad.toml": "error"}
    # passing: 5 checks; failing: 5 checks, 1 failed (tolerance[multi]); bad: 1 errored 'load'.
    assert data["tests"] == {"total": 11, "passed": 9, "failed": 1, "errored": 1}
    assert data["cases"] == {"total": 3, "passed": 1, "failed": 1, "errored": 1}
    # stderr: one line for the bad case, naming the file and the key; no traceback; then the
    # line saying the report was written.
    lines = _errors(result.stderr)
    assert (
        len(lines) == 2
        and "c-bad.toml" in lines[0]
        and "[validate] spilt: unknown key; did you mean 'split'?" in lines[0]
    )
    assert lines[1] == f"wrote {tmp_path / 'out' / 'report.xml'}"
    assert "Traceback" not in result.stderr

    root = ET.parse(junit).getroot()
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("11", "1", "1")
    suites = root.findall("testsuite")
    assert [Path(s.get("name", "")).name for s in suites] == [
        "a-failing.toml",
        "c-bad.toml",
        "b-passing.toml",
    ]
    for suite in suites:
        cases = suite.findall("testcase")
        assert suite.get("tests") == str(len(cases))
        assert suite.get("failures") == str(sum(c.find("failure") is not None for c in cases))
        assert suite.get("errors") == str(sum(c.find("error") is not None for c in cases))
    failing, bad, passing = suites
    (failure,) = failing.iter("failure")
    assert "2.34e-02" in failure.get("message", "") and "[validate] multi" in failure.get("message", "")
    (error,) = bad.iter("error")
    assert error.get("type") == "InputError" and "spilt" in error.get("message", "")
    assert len(passing.findall("testcase")) == N_BUILT_IN + 2
    # No temporary file left behind, whatever io/outputs.py names it (today ".report.xml.*.part").
    assert sorted(p.name for p in junit.parent.iterdir()) == ["report.xml"]


@pytest.mark.parametrize(
    ("files", "code"),
    [(["p"], 0), (["p", "f"], 1), (["p", "b"], 2), (["p", "f", "b"], 2)],
)
def test_exit_codes(tmp_path: Path, files: list[str], code: int) -> None:
    texts = {"p": PASSING, "f": FAILING, "b": BAD}
    paths = [str(write(tmp_path, f"{k}.toml", texts[k])) for k in files]
    result = run("validate", *paths)
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output


def test_missing_path_and_empty_folder(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    good = write(tmp_path, "p.toml", PASSING)
    result = run("validate", str(tmp_path / "nope.toml"), str(tmp_path / "empty"), str(good), "--json")
    assert result.exit_code == 2
    data = json.loads(result.stdout)
    assert [r["status"] for r in data["results"]] == ["error", "error", "passed"]
    assert "file not found" in data["results"][0]["tests"][0]["message"]
    assert "no case files" in data["results"][1]["tests"][0]["message"]
    assert len(_errors(result.stderr)) == 2


def test_fail_fast(tmp_path: Path) -> None:
    write(tmp_path, "a.toml", FAILING)
    write(tmp_path, "b.toml", PASSING)
    result = run("validate", str(tmp_path), "--fail-fast", "--json")
    assert result.exit_code == 1
    data = json.loads(result.stdout)
    # The failing case stops at its first failed check (tolerance[multi], the 4th); b is not run.
    assert [t["name"] for t in data["results"][0]["tests"]][-1] == "tolerance[multi]"
    assert len(data["results"]) == 1 and [Path(p).name for p in data["not_run"]] == ["b.toml"]


def test_summary_table(mixed: Path) -> None:
    result = run("validate", str(mixed))
    assert result.exit_code == 2
    out = result.stdout
    assert "9 passed, 1 failed, 1 errored" in out
    assert "slowest cases:" in out
    assert "FAILED" in out and "tolerance[multi]" in out and "[validate] multi" in out


def test_junit_write_is_atomic(tmp_path: Path) -> None:
    report = run_validation([str(write(tmp_path, "p.toml", PASSING))])
    target = tmp_path / "deep" / "r.xml"
    write_junit(report, target)
    first = target.read_text()
    assert ET.fromstring(first).get("tests") == "5"
    target.write_text("old report")
    write_junit(report, target)  # replaces an existing report
    assert target.read_text().startswith("<?xml")
    assert sorted(p.name for p in target.parent.iterdir()) == ["r.xml"]


def test_junit_unwritable_is_one_line(tmp_path: Path) -> None:
    blocker = write(tmp_path, "file", "a file where a folder is needed")
    good = write(tmp_path, "p.toml", PASSING)
    result = run("validate", str(good), "--junit", str(blocker / "r.xml"))
    assert result.exit_code == 2
    lines = _errors(result.stderr)
    assert len(lines) == 1 and "--junit" in lines[0] and "Traceback" not in result.stderr


def test_validate_help_example() -> None:
    result = run("validate", "--help")
    assert result.exit_code == 0 and "tetherdrag validate cases/ --junit report.xml" in result.output
