"""``tetherdrag export`` under hostile limits (issue 26): its size, signals, a file-size limit.

Needs CasADi (the ``test`` extra installs it; without it every test here is skipped, saying
so). The other hostile outputs of export (names at NAME_MAX, a real full disk, links to
another file system) are with every other command's in tests/io/test_hostile_outputs.py.
Oracles: the file system (bytes before and after, listings), ``casadi.Function.load`` on what
is left, and the exported file's size measured against the estimate.
"""

from __future__ import annotations

import functools
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import CASES, run, run_process, write

casadi = pytest.importorskip("casadi", reason="export needs CasADi (pip install 'tetherdrag[casadi]')")

CASE = CASES / "crosswind-main-tether.toml"


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, lines
    return lines[0]


@pytest.fixture
def old_export(tmp_path: Path) -> Path:
    """A good exported function (N = 5) where the next export writes, loadable by CasADi."""
    old = tmp_path / "d.casadi"
    assert run("export", str(CASE), "--out", str(old)).exit_code == 0
    assert casadi.Function.load(str(old)).name() == "tether_drag"
    return old


@pytest.mark.parametrize("n", ["100000", "200000", "1000000"])
@pytest.mark.parametrize("quadrature", ["midpoint", "gauss", "graded"])
def test_class_export_elements_beyond_the_size_limit_refused_before_building(
    tmp_path: Path, old_export: Path, n: str, quadrature: str
) -> None:
    """ "export -n 100000 ignores Ctrl-C, runs 110-200 s and replaces the old output with a
    0.5-1 GB file": an N whose function would pass the limit (16 MiB) is one line naming
    --elements, the estimate and the largest N, at once; the old file is kept."""
    before = old_export.read_bytes()
    start = time.monotonic()
    result = run("export", str(CASE), "--out", str(old_export), "-n", n, "-q", quadrature)
    assert time.monotonic() - start < 5  # two small functions are built, not the big one
    assert result.exit_code == 2 and result.stdout == ""
    line = _one_line(result.stderr)
    assert line.startswith(f"Error: --elements: N = {int(n):,} would export a function of about"), line
    assert "the limit is 16 MiB: N at most" in line
    assert old_export.read_bytes() == before and sorted(p.name for p in old_export.parent.iterdir()) == [
        "d.casadi"
    ]


def test_class_export_elements_of_the_case_beyond_the_limit_name_the_key(tmp_path: Path) -> None:
    """ "export -n 200000 [...]": N from the case's own [models] elements is refused alike,
    naming the file and the key."""
    case = write(tmp_path, CASE.read_text().replace("\nelements = 5 ", "\nelements = 200000 "))
    assert "elements = 200000" in Path(case).read_text()
    result = run("export", case, "--out", str(tmp_path / "d.casadi"))
    assert result.exit_code == 2
    assert _one_line(result.stderr).startswith(f"Error: {case}: [models] elements: N = 200,000 would export")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml"]


@pytest.mark.parametrize(
    ("case", "quadrature"),
    [
        ("crosswind-main-tether.toml", "midpoint"),
        ("crosswind-main-tether.toml", "graded"),
        ("isa-reynolds-main-tether.toml", "gauss"),
        ("table-wind-main-tether.toml", "graded"),
    ],
)
def test_the_size_estimate_is_the_exported_size(case: str, quadrature: str) -> None:
    # The limit's estimate against the file itself at N = 200 (12 times the larger probe): within
    # 5 %, never more than 0.5 % below (graded's first panels cost a little more a node: 3.5 %
    # above for the table wind's kinks).
    from tetherdrag_cli.io.case import load_case
    from tetherdrag_cli.physics.symbolic import casadi_segment_function
    from tetherdrag_cli.studies.export import casadi_file_bytes, estimated_export_bytes

    loaded = load_case(CASES / case)
    assert loaded.states is not None
    build = functools.partial(
        casadi_segment_function,
        loaded.environment,
        float(loaded.states.diameter[0]),
        loaded.epsilon,
        quadrature,
        rule=loaded.rule,
        layout_states=loaded.states,
    )
    estimate, per_element = estimated_export_bytes(build, 200)
    actual = len(casadi_file_bytes(build(200)))
    assert 0.995 * actual <= estimate <= 1.05 * actual, (estimate, actual)
    assert 4_000 < per_element < 20_000  # bytes a node: 5 to 17 kB for the shipped cases


def _handles_sigterm(pid: int) -> bool:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc to see the handlers")
@pytest.mark.parametrize(("name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_class_export_stops_on_a_signal_and_writes_nothing(old_export: Path, name: str, code: int) -> None:
    """ "export -n 100000 ignores Ctrl-C [...]; SIGTERM kills it with no word"; "export -n
    200000: SIGINT hangs (201 s), SIGTERM dies by the signal (-15) with a traceback": a signal
    in the build (N = 3000, just under the limit: seconds of work) stops it at once, one line,
    exit 128 + the signal, the old file kept. SIGINT is restored to Python's handler in the
    child (a background job inherits it ignored)."""
    before = old_export.read_bytes()
    process = subprocess.Popen(
        [sys.executable, "-m", "tetherdrag_cli", "export", str(CASE), "--out", old_export.name, "-n", "3000"],
        cwd=old_export.parent,
        env={**os.environ, "TETHERDRAG_PLAIN": "1", "PYTHONDONTWRITEBYTECODE": "1"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.default_int_handler),
    )
    try:
        deadline = time.monotonic() + 60
        # the handlers are installed before CasADi is imported; 1.5 s of CPU is inside the build
        while not (_handles_sigterm(process.pid) and _cpu_seconds(process.pid) > 1.5):
            assert process.poll() is None, "export ended before it could be signalled"
            assert time.monotonic() < deadline, "export did not start"
            time.sleep(0.02)
        sent = time.monotonic()
        process.send_signal(getattr(signal, name))
        _, stderr = process.communicate(timeout=30)
        waited = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == code, stderr
    assert _one_line(stderr) == "interrupted: nothing written to d.casadi"
    assert waited < 10
    assert old_export.read_bytes() == before
    assert sorted(p.name for p in old_export.parent.iterdir()) == ["d.casadi"]


def test_class_a_signal_swallowed_by_casadi_still_stops() -> None:
    """ "export -n 100000 ignores Ctrl-C": CasADi swallows the exception a signal handler raises
    inside its own calls; the signal is remembered, and the next check between nodes raises."""
    from tetherdrag_cli.commands.interrupts import Interrupted, raise_if_interrupted, signals_raise

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are set in the main thread only")
    x = casadi.SX.sym("x", 3)
    total = casadi.SX.zeros(3)
    with signals_raise():
        threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()
        stopped_by_the_handler = False
        try:
            start = time.monotonic()
            while time.monotonic() - start < 1.0:  # CasADi calls, in which the handler runs
                total = total + casadi.sqrt(casadi.dot(x, x) + 1e-3) * x
        except Interrupted:
            stopped_by_the_handler = True
        with pytest.raises(Interrupted) as stop:
            raise_if_interrupted()
        assert stop.value.signum == signal.SIGINT
    print(f"the handler's own exception {'arrived' if stopped_by_the_handler else 'was swallowed'}")
    raise_if_interrupted()  # outside the block: nothing pending


@pytest.mark.parametrize("limit", [0, 16_384, 30_000])
def test_class_export_under_a_file_size_limit_keeps_the_old_file(old_export: Path, limit: int) -> None:
    """ "export on a full disk, under ulimit -f, or when the disk fills during the write prints
    'wrote d.casadi', exits 0 and replaces the good file with a truncated one (16384 bytes
    that casadi.Function.load refuses)": a function of 130 kB (N = 25) under the limit at
    its start, at CasADi's 16 kB and within it is one line, exit 2 (SIGXFSZ does not kill
    it), and the old file still loads."""
    before = old_export.read_bytes()

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    result = run_process("export", CASE, "--out", old_export, "-n", "25", preexec=limited)
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert _one_line(result.stderr) == f"Error: --out: no space left writing {old_export}; nothing written"
    assert old_export.read_bytes() == before
    assert casadi.Function.load(str(old_export)).name() == "tether_drag"
    assert sorted(p.name for p in old_export.parent.iterdir()) == ["d.casadi"]


def test_export_never_writes_through_casadis_own_save(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Function.save writes the file itself and does not report a failed write: export must not
    # call it (the bytes are serialised in memory, written by io/outputs, their size checked).
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("casadi.Function.save called")

    monkeypatch.setattr(casadi.Function, "save", refuse)
    out = tmp_path / "d.casadi"
    result = run("export", str(CASE), "--out", str(out))
    assert result.exit_code == 0, result.output
    assert casadi.Function.load(str(out)).name() == "tether_drag"


@pytest.mark.parametrize(
    "error",
    [
        MemoryError(),
        RuntimeError("std::bad_alloc"),
        NotImplementedError("Wrong number or type of arguments for function 'StringSerializer_encode'."),
    ],
    ids=["MemoryError", "bad_alloc", "swig"],
)
def test_class_export_out_of_memory_is_one_line(
    old_export: Path, monkeypatch: pytest.MonkeyPatch, error: BaseException
) -> None:
    """ "export -n 100000 [...] replaces the old output with a 0.5-1 GB file" under a memory
    limit (``ulimit -v``): CasADi's ways of running out of memory (measured at 140-200 MB for
    N = 3000: ``std::bad_alloc``, and SWIG failing to hand over the serialised text) are one
    line naming N, the old file kept."""
    from tetherdrag_cli.studies import export as studies_export

    def exhausted(function: object) -> str:
        raise error

    before = old_export.read_bytes()
    monkeypatch.setattr(studies_export, "casadi_file_text", exhausted)
    result = run("export", str(CASE), "--out", str(old_export), "-n", "20")
    assert result.exit_code == 2
    assert _one_line(result.stderr) == (
        "Error: --elements: out of memory building the function of N = 20 nodes; give a smaller N"
    )
    assert old_export.read_bytes() == before


def test_casadi_that_cannot_be_loaded_is_not_said_to_be_missing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Installed but not loadable (under ulimit -v: "libcasadi.so: failed to map segment from
    # shared object") is not "pip install": the reason is given.
    import builtins

    real_import = builtins.__import__

    def failing(name: str, *args: object, **kwargs: object) -> object:
        if name == "casadi":
            raise ImportError("libcasadi.so.3.7: failed to map segment from shared object")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", failing)
    result = run("export", str(CASE), "--out", str(tmp_path / "never.casadi"))
    assert result.exit_code == 2
    assert _one_line(result.stderr) == (
        "Error: export --format casadi: CasADi cannot be loaded "
        "(libcasadi.so.3.7: failed to map segment from shared object)"
    )
    assert list(tmp_path.iterdir()) == []
