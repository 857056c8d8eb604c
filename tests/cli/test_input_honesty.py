"""Issue 12, inputs and honesty: every class of defect through the CLI.

- the reference on a C_D table with a narrow peak: against scipy's quad split at the peak
  (crossings in closed form), and the N_E that ``convergence`` certifies checked against it;
- no NaN or infinity with exit 0: the issue's inputs are refused by the case-file ranges, and a
  non-finite result is a one-line error;
- nan/inf options refused in one line;
- input files: FIFO, /dev/zero, directory, dangling link, unreadable, size, depth, BOM, a
  one-instant export, the frame error's file;
- a property test: random valid cases (inside the documented ranges) print only finite numbers.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run, run_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from tetherdrag_cli.io.case import MAX_ISA_HEIGHT, RANGES, Range

DATA = ROOT / "tests" / "data"


def one_line_error(result, *needles: str) -> str:
    """Exit 2, nothing on stdout, one line on stderr holding every needle, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert "Traceback" not in result.stderr
    return lines[0]


# --- the reference on a narrow peak -------------------------------------------------------------

RHO, MU, D, V = 1.225, 1.789e-5, 0.004, 15.0
K = RHO * V * D / MU  # Re = K phi along the segment below (|u_a| = V phi) [-]
PEAK = [[1e3, 1.0], [2.5e3, 1.0], [2.51e3, 30.0], [2.52e3, 1.0], [1e5, 1.0]]


def _peak_case(tmp_path: Path) -> Path:
    path = tmp_path / "peak.toml"
    path.write_text(
        f"""
[segment]
diameter = {D}
upper = {{ position = [100.0, 0.0, 100.0], velocity = [{-V}, 0.0, 0.0] }}
lower = {{ position = [0.0, 0.0, 0.0] }}
[drag]
model = "reynolds"
correlation = "table"
points = {PEAK}
[air]
density = {RHO}
viscosity = {MU}
[wind]
profile = "uniform"
speed = 0.0
[models]
elements = 8
"""
    )
    return path


def _peak_oracle(n_elements: int | None = None) -> float:
    """x drag: int_0^1 C_D(K phi) rho/2 (V phi)^2 d l_perp dphi, l_perp = L sin 45 deg = 100 m
    (u_a along x, t = (100, 0, 100)); with ``n_elements`` the midpoint rule of the same (eps=0)."""
    re_pts = np.log10([p[0] for p in PEAK])
    cd_pts = [p[1] for p in PEAK]

    def f(phi: float) -> float:
        re = max(K * phi, 1e-300)
        return float(np.interp(math.log10(re), re_pts, cd_pts)) * RHO / 2 * (V * phi) ** 2 * D * 100.0

    if n_elements is not None:
        return sum(f((e + 0.5) / n_elements) for e in range(n_elements)) / n_elements
    points = [p[0] / K for p in PEAK if 0 < p[0] / K < 1]
    value, _ = quad(f, 0.0, 1.0, points=points, limit=500, epsabs=0, epsrel=1e-13)
    return value


def test_reference_on_a_narrow_peak_matches_quad(tmp_path: Path) -> None:
    # Issue 12: this table gave a reference 49 % low, estimate 1e-16, "converged, 1 interval".
    result = run("evaluate", str(_peak_case(tmp_path)), "--json")
    assert result.exit_code == 0, result.output
    ref = json.loads(result.stdout)["reference"]
    truth = _peak_oracle()
    error = abs(ref["total"][0] - truth) / truth
    assert ref["converged"] and error < 1e-12
    assert error <= ref["error_estimate"] + 1e-13  # honest: quad's own tolerance on top
    assert ref["n_intervals"] > 1


def test_convergence_certifies_only_what_holds(tmp_path: Path) -> None:
    # The sweep's errors of the total are those of the midpoint rule against the independent
    # integral, and the N_E it says meets 1 % meets it (it certified N_E = 8 when the reference
    # missed the peak). The element models' smoothing (eps = 1e-6) moves the errors by ~1e-14.
    result = run("convergence", str(_peak_case(tmp_path)), "--json", "-t", "1e-2")
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    truth = _peak_oracle()
    rows = [r for r in payload["rows"] if r["model"] == "multi"]
    assert len(rows) >= 5
    for row in rows:
        expected = abs(_peak_oracle(row["n_elements"]) - truth) / truth
        assert abs(row["error"]["total"] - expected) <= 1e-9 + 1e-6 * expected, row["n_elements"]
    n = payload["elements_needed"]["1e-2"]["n_elements"]
    assert abs(_peak_oracle(n) - truth) / truth <= 1e-2
    assert abs(_peak_oracle(8) - truth) / truth > 1e-2  # the old answer does not hold


# --- no NaN or infinity with exit 0 -------------------------------------------------------------

BASE = """
[segment]
diameter = {diameter}
upper = {{ position = [100.0, 0.0, {z}], velocity = [{v}, 0.0, 0.0] }}
lower = {{ position = [0.0, 0.0, 0.0] }}
[wind]
profile = "uniform"
speed = 10.0
"""


@pytest.mark.parametrize(
    ("fields", "extra", "key"),
    [
        ({"z": 45000.0}, '[air]\nmodel = "isa"\n', "[segment.upper] position"),
        ({"diameter": 1e308}, "", "[segment] diameter"),
        ({}, "[drag]\ncd = 1e308\n", "[drag] cd"),
        ({}, "[air]\ndensity = 1e308\n", "[air] density"),
        ({"v": 1e160}, "", "[segment.upper] velocity"),
        ({"z": 1e308}, "", "[segment.upper] position"),
        ({}, "[drag]\nepsilon = 1e200\n", "[drag] epsilon"),
    ],
)
def test_the_issues_inputs_are_refused_by_their_range(tmp_path: Path, fields, extra: str, key: str) -> None:
    values = {"diameter": 0.004, "z": 100.0, "v": 0.0} | fields
    path = tmp_path / "c.toml"
    path.write_text(BASE.format(**values) + extra)
    for command in ("evaluate", "check", "convergence"):
        one_line_error(run(command, str(path)), str(path), key)
    one_line_error(run("evaluate", str(path), "--json"), str(path), key)
    result = run("validate", str(path))  # reports the case as errored, with the same line
    assert result.exit_code == 2 and f"{path}: {key}" in result.stderr.replace("\n", "")


def test_a_segment_of_1e_300_m_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text(
        BASE.format(diameter=0.004, z=100.0, v=0.0).replace("[100.0, 0.0, 100.0]", "[1e-300, 0.0, 0.0]")
    )
    one_line_error(run("evaluate", str(path)), str(path), "[segment] upper", "at least 0.001 m")


def test_every_range_is_documented() -> None:
    # docs/case-format.md lists each key of RANGES with its bounds, as the code has them.
    text = (ROOT / "docs" / "case-format.md").read_text()
    for key, ranges in RANGES.items():
        rows = [line for line in text.splitlines() if line.startswith("|") and f"`{key}`" in line]
        assert rows, key
        for r in ranges if isinstance(ranges, tuple) else (ranges,):
            assert any(f"{r.low:g}" in row and f"{r.high:g}" in row for row in rows), (key, rows)
    assert f"{MAX_ISA_HEIGHT:g}" in text


def test_a_non_finite_result_is_a_one_line_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Inside the ranges no state is known to overflow; poison the drag density to prove the path:
    # evaluate, check and convergence refuse with the case's name, validate marks it errored.
    import tetherdrag_cli.physics.elements as elements

    original = elements.drag_density

    def poisoned(*args, **kwargs):
        return original(*args, **kwargs) * np.nan

    monkeypatch.setattr(elements, "drag_density", poisoned)
    path = ROOT / "cases" / "note-worked-example.toml"
    one_line_error(run("evaluate", str(path)), str(path), "non-finite result")
    one_line_error(run("check", str(path)), str(path), "non-finite result")
    one_line_error(run("convergence", str(path), "--sweep", "1,2,4"), str(path), "non-finite result")
    result = run("validate", str(path))
    assert result.exit_code == 2 and "non-finite result" in result.output + result.stderr
    result = run(
        "trajectory",
        str(DATA / "awebox-single-kite.csv"),
        "--case",
        str(ROOT / "cases" / "awebox-single-kite.toml"),
    )
    one_line_error(result, "awebox-single-kite.csv (segment 10)", "non-finite result", "instant")


# --- options ------------------------------------------------------------------------------------

CASE = str(ROOT / "cases" / "note-worked-example.toml")


@pytest.mark.parametrize(
    "args",
    [
        ["evaluate", CASE, "--reference-tolerance", "nan"],
        ["evaluate", CASE, "--reference-tolerance", "inf"],
        ["check", CASE, "--force-tolerance", "nan"],
        ["check", CASE, "--moment-tolerance", "inf"],
        ["check", CASE, "--axial-tolerance", "-inf"],
        ["check", CASE, "--power-tolerance", "nan"],
        ["cd", "--smoothing", "inf"],
        ["cd", "--smoothing", "nan"],
        ["cd", "--range", "1", "inf"],
        ["cd", "--range", "nan", "10"],
        ["convergence", CASE, "-t", "nan"],
        ["trajectory", str(DATA / "awebox-single-kite.csv"), "--case", CASE, "--tolerance", "nan"],
    ],
)
def test_non_finite_options_are_refused_in_one_line(args: list[str]) -> None:
    option = [a for a in args if a.startswith("-") and a not in ("-inf",)][-1]
    one_line_error(run(*args), option)


def test_out_of_range_option_is_one_line() -> None:
    one_line_error(
        run("evaluate", CASE, "--reference-tolerance", "1"), "--reference-tolerance", "not in the range"
    )


# --- input files --------------------------------------------------------------------------------


def test_fifo_and_dev_zero_do_not_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "case.toml"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "a FIFO"), (Path("/dev/zero"), "a character device")):
        proc = run_process("evaluate", path, timeout=60)
        assert proc.returncode == 2 and proc.stdout == ""
        (line,) = proc.stderr.strip().splitlines()
        assert f"{path}: not a regular file ({kind})" in line


def test_directory_dangling_and_unreadable_inputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    one_line_error(run("evaluate", str(tmp_path)), f"{tmp_path}: is a directory")
    one_line_error(run("trajectory", str(tmp_path), "--case", CASE), f"{tmp_path}: is a directory")
    one_line_error(run("cd", "--case", str(tmp_path)), f"{tmp_path}: is a directory")
    link = tmp_path / "gone.toml"
    link.symlink_to(tmp_path / "nowhere.toml")
    one_line_error(run("evaluate", str(link)), f"{link}: dangling link")
    # unreadable: the tests may run as root (who reads everything), so the refusal is simulated
    real_open = os.open

    def refuse(path, flags, *args, **kwargs):
        if str(path).endswith("locked.toml"):
            raise PermissionError(13, "Permission denied")
        return real_open(path, flags, *args, **kwargs)

    locked = tmp_path / "locked.toml"
    locked.write_text(Path(CASE).read_text())
    monkeypatch.setattr(os, "open", refuse)
    one_line_error(run("evaluate", str(locked)), f"{locked}: cannot read (Permission denied)")


def test_large_and_deep_case_files(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (10 * 1024 * 1024 + 1))
    one_line_error(run("evaluate", str(big)), f"{big}: too large")
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")  # RecursionError in tomllib before
    one_line_error(run("evaluate", str(deep)), f"{deep}: nested too deeply")
    deep.write_text("x = " + "[" * 40 + "]" * 40 + "\n")  # parses, but deeper than any case
    one_line_error(run("evaluate", str(deep)), f"{deep}: nested too deeply")


def test_byte_order_marks_are_accepted(tmp_path: Path) -> None:
    plain = run("evaluate", CASE, "--json")
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + Path(CASE).read_bytes())
    with_bom = run("evaluate", str(bom), "--json")
    assert with_bom.exit_code == 0, with_bom.output
    assert json.loads(with_bom.stdout)["reference"] == json.loads(plain.stdout)["reference"]
    export = tmp_path / "bom.csv"
    export.write_bytes(b"\xef\xbb\xbf" + (DATA / "awebox-single-kite.csv").read_bytes())
    template = str(ROOT / "cases" / "awebox-single-kite.toml")
    a = run("trajectory", str(export), "--case", template, "--json")
    b = run("trajectory", str(DATA / "awebox-single-kite.csv"), "--case", template, "--json")
    assert a.exit_code == 0, a.output
    assert json.loads(a.stdout)["segments"] == json.loads(b.stdout)["segments"]


def test_validate_dir_reports_a_dangling_link(tmp_path: Path) -> None:
    (tmp_path / "good.toml").write_text(Path(CASE).read_text())
    (tmp_path / "bad.toml").symlink_to(tmp_path / "missing.toml")
    result = run("validate", str(tmp_path), "--json")
    assert result.exit_code == 2
    assert "bad.toml" in result.stdout and "dangling link" in result.stdout


def test_one_instant_export(tmp_path: Path) -> None:
    lines = (DATA / "awebox-single-kite.csv").read_text().splitlines()
    export = tmp_path / "one.csv"
    export.write_text("\n".join(lines[:2]) + "\n")
    result = run("trajectory", str(export), "--case", str(ROOT / "cases" / "awebox-single-kite.toml"))
    one_line_error(result, f"{export}: column time", "a single instant")


def test_the_frame_error_names_its_file(tmp_path: Path) -> None:
    path = tmp_path / "parallel.toml"
    path.write_text(
        BASE.format(diameter=0.004, z=0.0, v=0.0).replace("[100.0, 0.0, 0.0]", "[0.0, 100.0, 0.0]")
        + '[models]\nrule = "document"\n'
    )
    one_line_error(run("evaluate", str(path)), f"{path}: ", "tether frame is undefined")
    one_line_error(run("convergence", str(path)), f"{path}: ", "tether frame is undefined")


# --- property: random valid cases print only finite numbers -------------------------------------


def _inside(r: Range, positive: bool = False) -> st.SearchStrategy[float]:
    """Log-uniform over a positive range, uniform otherwise; ends included."""
    if positive or r.low > 0:
        lo, hi = math.log10(max(r.low, 1e-300)), math.log10(r.high)
        return st.floats(lo, hi).map(lambda e: min(max(10.0**e, r.low), r.high))
    return st.one_of(st.sampled_from([r.low, r.high, 0.0]), st.floats(r.low, r.high))


def _rng(key: str) -> Range:
    r = RANGES[key]
    assert isinstance(r, Range)
    return r


@st.composite
def valid_cases(draw) -> str:
    pos = _rng("[segment.upper] position")
    vel = _rng("[segment.upper] velocity")
    isa = draw(st.booleans())
    top = MAX_ISA_HEIGHT if isa else pos.high

    def position() -> list[float]:
        xy = [draw(_inside(pos)) for _ in range(2)]
        return [*xy, draw(st.floats(pos.low, top))]

    upper, lower = position(), position()
    if math.dist(upper, lower) < 1e-3:
        upper[0] = lower[0] + (1.0 if lower[0] < 0 else -1.0)
    vectors = [[draw(_inside(vel)) for _ in range(3)] for _ in range(2)]
    lines = [
        "[segment]",
        f"diameter = {draw(_inside(_rng('[segment] diameter'))):.17g}",
        f"upper = {{ position = {upper}, velocity = {vectors[0]} }}",
        f"lower = {{ position = {lower}, velocity = {vectors[1]} }}",
        "[drag]",
        f"epsilon = {draw(st.sampled_from([0.0, 1e-6, draw(st.floats(0.0, 1.0))])):.17g}",
    ]
    model = draw(st.sampled_from(["constant", "awebox-piecewise", "white", "table"]))
    if model == "constant":
        lines.append(f"cd = {draw(_inside(_rng('[drag] cd'))):.17g}")
    else:
        lines += ['model = "reynolds"', f'correlation = "{model}"']
        if model == "awebox-piecewise":
            lines.append(f"smoothing = {draw(_inside(_rng('[drag] smoothing'))):.17g}")
        if model == "table":
            re_r, cd_r = RANGES["[drag] points"]  # type: ignore[misc]
            res = sorted(set(draw(st.lists(_inside(re_r), min_size=2, max_size=6))))
            if len(res) < 2:
                res = [re_r.low, re_r.high]
            cds = [draw(_inside(cd_r)) for _ in res]
            lines.append(f"points = {[[r, c] for r, c in zip(res, cds, strict=True)]}")
    if draw(st.booleans()):
        lines += ['law = "crossflow"', f"ct = {draw(st.floats(0.0, 10.0)):.17g}"]
    lines.append("[air]")
    if isa:
        lines.append('model = "isa"')
    else:
        lines.append(f"density = {draw(_inside(_rng('[air] density'))):.17g}")
        lines.append(f"viscosity = {draw(_inside(_rng('[air] viscosity'))):.17g}")
    lines.append("[wind]")
    profile = draw(st.sampled_from(["uniform", "power", "log", "table"]))
    lines.append(f'profile = "{profile}"')
    if profile == "table":
        heights = sorted(set(draw(st.lists(_inside(_rng("[wind] heights")), min_size=2, max_size=6))))
        if len(heights) < 2:
            heights = [0.0, 100.0]
        speeds = [draw(st.floats(0.0, 1e3)) for _ in heights]
        lines += [f"heights = {heights}", f"speeds = {speeds}"]
    else:
        lines.append(f"speed = {draw(st.floats(0.0, 1e3)):.17g}")
        z_ref = draw(_inside(_rng("[wind] reference_height")))
        lines.append(f"reference_height = {z_ref:.17g}")
        if profile == "power":
            lines.append(f"exponent = {draw(st.floats(0.0, 0.999)):.17g}")
        if profile == "log":
            lines.append(f"roughness = {min(draw(_inside(_rng('[wind] roughness'))), z_ref / 2):.17g}")
    lines += ["[models]", f"elements = {draw(st.integers(1, 2000))}"]
    return "\n".join(lines) + "\n"


def _numbers(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _numbers(v)
    elif isinstance(value, list):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, float | int) and not isinstance(value, bool):
        yield value


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=valid_cases())
def test_random_valid_cases_print_finite_numbers(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    path = tmp_path_factory.mktemp("case") / "random.toml"
    path.write_text(text)
    result = run("evaluate", str(path), "--json")
    assert result.exit_code == 0, (text, result.output, result.stderr)
    payload = json.loads(result.stdout)
    assert all(math.isfinite(x) for x in _numbers(payload)), text
    # every force of every model is a number (null only for undefined normalised errors)
    for name in ("split", "single", "multi"):
        for q in ("total", "upper", "lower", "moment"):
            assert all(v is not None for v in payload["models"][name][q]), (name, q, text)
    for q in ("total", "upper", "lower", "moment"):
        assert all(v is not None for v in payload["reference"][q]), (q, text)
