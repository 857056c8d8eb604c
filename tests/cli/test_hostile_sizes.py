"""The largest N_E every command accepts: a result in bounded time and memory, or one line.

Issue 26, "Hangs": "``evaluate -q gauss -n 20000`` (and ``-n 6000``: a dense eigenproblem) runs
for minutes and ignores Ctrl-C for 18 s; ``-n 1e6`` gauss/graded and ``convergence`` gauss sweeps
to 16384 end in tracebacks (3.2 GB matrices). Bound the rule's cost ..., estimate memory first,
keep the process interruptible."
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import CASES, run
from input_files import sample_states, write_states

from tetherdrag_cli.physics.quadrature import QUADRATURES, QuadratureEntry

CASE = str(CASES / "crosswind-main-tether.toml")  # log wind, ground node: graded splits and grades


def _one_line(stderr: str) -> str:
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def test_class_gauss_rule_of_many_elements_evaluates_in_seconds() -> None:
    """Issue 26: "``evaluate -q gauss -n 20000`` (and ``-n 6000``: a dense eigenproblem) runs for
    minutes": the Gauss rule costs O(N), and its numbers are the case's drag (to its
    smoothing bias, 5e-8 there)."""
    start = time.process_time()
    result = run("evaluate", CASE, "-q", "gauss", "-n", "20000", "--json")
    assert time.process_time() - start < 10.0
    assert result.exit_code == 0, result.stderr
    multi = json.loads(result.stdout)["models"]["multi"]
    assert multi["n_elements"] == 20000 and multi["error"]["total"] < 1e-6


@pytest.mark.parametrize("rule", ["gauss", "graded"])
def test_class_million_element_rules_end_in_a_result(rule: str) -> None:
    """Issue 26: "``-n 1e6`` gauss/graded ... end in tracebacks (3.2 GB matrices)": the largest
    N_E the option accepts gives a result, as midpoint and trapezoid do."""
    result = run("evaluate", CASE, "-q", rule, "-n", "1000000", "--json")
    assert result.exit_code == 0, result.stderr
    assert "Traceback" not in result.stderr
    multi = json.loads(result.stdout)["models"]["multi"]
    # the smoothing bias grows like N^2 (eps / w_i): 9e-5 at 10^6 with epsilon = 1e-6 m
    assert multi["n_elements"] == 1_000_000 and multi["error"]["total"] < 1e-3


def test_class_convergence_gauss_sweep_to_16384_ends_in_a_result() -> None:
    """Issue 26: "``convergence`` gauss sweeps to 16384 end in tracebacks": the sweep runs (and
    its answers' evaluations beyond the sweep too)."""
    result = run("convergence", CASE, "-q", "gauss", "--sweep", "1..16384", "--json")
    assert result.exit_code == 0, result.stderr
    rows = json.loads(result.stdout)["rows"]
    assert max(row["n_elements"] for row in rows) >= 16384


def test_class_batch_builds_a_state_dependent_rule_per_run_of_states(tmp_path: Path, rng) -> None:  # type: ignore[no-untyped-def]
    """Issue 26: "estimate memory first": ``batch --quadrature graded`` built the rule's nodes
    for a whole chunk at once, 16 N bytes per state (16 GB for 1000 states at N = 10^6, a
    traceback); they are built for each run of states the numpy path computes (a single state
    at N = 10^5), with the same results."""
    states = write_states(tmp_path / "s.h5", sample_states(rng, 12))
    asked: list[int] = []
    graded = QUADRATURES["graded"]

    def recording(n_elements, states, environment):  # type: ignore[no-untyped-def]
        asked.append(len(states))
        return graded.build(n_elements, states, environment)

    QUADRATURES.register("graded", QuadratureEntry(recording, state_dependent=True), replace=True)
    try:
        args = ["batch", str(states), "--case", CASE, "--quadrature", "graded", "--models", "multi"]
        result = run(*args, "-n", "100000", "--out", str(tmp_path / "r.h5"), "-q")
    finally:
        QUADRATURES.register("graded", graded, replace=True)
    assert result.exit_code == 0, result.stderr
    assert asked and max(asked) == 1 and sum(asked) == 12


@pytest.mark.parametrize(
    "args",
    [
        ["evaluate", CASE, "-n", "1e6"],
        ["evaluate", CASE, "-n", str(2**63)],
        ["evaluate", CASE, "-n", "1000001"],
        ["check", CASE, "-n", str(10**9)],
        ["batch", "s.h5", "--case", CASE, "--out", "r.h5", "-n", str(10**9)],
        ["convergence", CASE, "--sweep", f"1..{2**63}"],
        ["convergence", CASE, "--sweep", "1,2,1000000000"],
        ["convergence", CASE, "--sweep", "9" * 5000],
        ["trajectory", "e.csv", "--case", CASE, "--sweep", f"1..{10**9}"],
    ],
)
def test_class_huge_element_counts_are_refused_in_one_line(args: list[str]) -> None:
    """Issue 26: "a huge N_E (1e6, 1e9, 2**63) anywhere it is accepted": beyond the largest N_E
    (10^6), one line naming the option and the limit, exit code 2, before any file is read."""
    result = run(*args)
    assert result.exit_code == 2
    line = _one_line(result.stderr)
    assert ("--elements" in line or "--sweep" in line) and ("1000000" in line or "integer" in line)


def test_class_case_file_elements_beyond_the_limit_are_refused(tmp_path: Path) -> None:
    """Issue 26: the same N_E from a case file (``[models] elements``, read by ``validate`` and
    every command): one line naming the file and the key."""
    text = Path(CASE).read_text()
    for value in ("1000001", str(2**63), "1e9"):
        case = tmp_path / f"c{len(value)}.toml"
        case.write_text(text.replace("[models]", f"[models]\nelements = {value}", 1))
        for command in ("evaluate", "validate"):
            result = run(command, str(case))
            assert result.exit_code == 2, (command, value, result.stdout)
            line = _one_line(result.stderr)
            assert str(case) in line and "elements" in line


def _cpu_seconds(pid: int) -> float:
    utime, stime = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[11:13]
    return (int(utime) + int(stime)) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc for the CPU time")
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_class_million_element_gauss_evaluation_stops_at_a_signal(signum: int, code: int) -> None:
    """Issue 26: "... and ignores Ctrl-C for 18 s ... keep the process interruptible": signalled
    while it builds and evaluates the Gauss rule of a million nodes, ``evaluate`` stops within
    about a second, one line, exit 130 (SIGINT) or 143 (SIGTERM)."""
    # eight times the case: about 0.5 s of CPU time each after the imports' 0.3 s
    command = [
        sys.executable,
        "-m",
        "tetherdrag_cli",
        "evaluate",
        *[CASE] * 8,
        "-q",
        "gauss",
        "-n",
        "1000000",
    ]
    env = {**os.environ, "TETHERDRAG_PLAIN": "1"}
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while _cpu_seconds(process.pid) < 1.0:  # past the imports, inside the computation
            assert process.poll() is None and time.monotonic() < deadline, process.stderr
            time.sleep(0.02)
        sent = time.monotonic()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=30)
        waited = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == code, stderr
    assert _one_line(stderr) == "interrupted"
    assert waited < 5.0  # about 0.1 s; generous for a loaded machine
