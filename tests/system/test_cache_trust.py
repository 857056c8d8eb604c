"""Issue 26, "the compiled-kernel cache": a cache is code, trusted no more than the place it
lives in, and bound to the source that made it.

Expected behaviour (system/trust.py and system/compiled.py's notes, after ssh's rules for its
keys): a cache file or directory not owned by the running user or root, or writable by group or
others, is refused; a file whose header's binding (sources, toolchain, CPU, triple) is not this
process's, whose symbol is another kernel's, or whose external symbols are not the kernels'
(``system``) is refused; a refused file or directory is one line on stderr and the kernel is
compiled again. The oracle of every number is the numpy path (``TETHERDRAG_NO_NUMBA=1``), which
shares no code with the compiled loop.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import CASES, python_code

from tetherdrag_cli.io.hdf5_codec import SHUFFLE_KERNEL
from tetherdrag_cli.physics.fast import FUSED_KERNEL
from tetherdrag_cli.system import compiled as native
from tetherdrag_cli.system.trust import UntrustedPlace, directory_problem, read_trusted

pytest.importorskip("numba")

CASE = str(CASES / "crosswind-main-tether.toml")
# ``tetherdrag ARGS`` in a process of its own (under coverage where the suite is measured).
CLI = "import sys; from tetherdrag_cli.cli import main; sys.argv[0] = 'tetherdrag'; main()"
NOT_ROOT = not hasattr(os, "geteuid") or os.geteuid() != 0


def tetherdrag(*args: str | Path, cache: Path, **env: str) -> subprocess.CompletedProcess[str]:
    """A whole ``tetherdrag`` run with the kernel cache ``cache`` and ``env`` added."""
    environment = {**os.environ, "TETHERDRAG_CACHE_DIR": str(cache), "TETHERDRAG_PLAIN": "1", **env}
    environment.pop("TETHERDRAG_NO_NUMBA", None)
    command = python_code(CLI, *map(str, args))
    return subprocess.run(command, capture_output=True, text=True, env=environment, timeout=600)


def errors_of(done: subprocess.CompletedProcess[str]) -> list[str]:
    """The lines of stderr but the run's summary ("wrote ...") and coverage's notes."""
    return [
        line
        for line in done.stderr.splitlines()
        if line.strip() and "Coverage" not in line and not line.startswith("wrote ")
    ]


@pytest.fixture(scope="module")
def states(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    """A states file of 300 states and its results on the numpy path (the oracle)."""
    here = tmp_path_factory.mktemp("states")
    done = tetherdrag("batch", "--example", here / "s.h5", "--states", "300", cache=here / "unused")
    assert done.returncode == 0, done.stderr
    done = tetherdrag(
        "batch", here / "s.h5", "--case", CASE, "--out", here / "numpy.h5", cache=here / "unused",
        TETHERDRAG_NO_NUMBA="1",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return here / "s.h5", results(here / "numpy.h5")


def results(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        return {
            f"{model}/{q}": f[f"results/{model}/{q}"][()]
            for model in ("split", "single", "multi")
            for q in ("total", "upper", "lower")
        }


def assert_right(path: Path, oracle: dict[str, np.ndarray]) -> None:
    """The results of ``path`` are the numpy path's to round-off (never 0.0 or 1234.5)."""
    got = results(path)
    for name, expected in oracle.items():
        scale = np.max(np.abs(expected))
        assert scale > 0 and np.max(np.abs(got[name] - expected)) <= 1e-12 * scale, name


@pytest.fixture(scope="module")
def filled(tmp_path_factory: pytest.TempPathFactory, states: tuple[Path, dict[str, np.ndarray]]) -> Path:
    """A cache directory of this user, filled by a first run: one file per kernel."""
    cache = tmp_path_factory.mktemp("kernels")
    done = tetherdrag("batch", states[0], "--case", CASE, "--out", cache.parent / "first.h5", cache=cache)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name.split("-")[0] for p in cache.iterdir()) == ["byte", "fused"]
    return cache


def kernel_file(cache: Path, spec: native.KernelSpec) -> Path:
    (found,) = cache.glob(f"{spec.name}-*.kernel")
    return found


def cache_file(header: dict[str, object], obj: bytes) -> bytes:
    """A cache file's bytes with a valid self-checksum of ``obj``."""
    header = {**header, "size": len(obj), "sha256": hashlib.sha256(obj).hexdigest()}
    return native.MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + obj


def private_copy(filled: Path, where: Path) -> Path:
    shutil.copytree(filled, where)
    os.chmod(where, 0o700)
    return where


# -- the place: ownership and mode, as ssh checks a key ---------------------------------------


def test_class_cache_directory_writable_by_others_is_refused(tmp_path: Path) -> None:
    place = tmp_path / "cache"
    place.mkdir(mode=0o700)
    assert directory_problem(place) == ""
    for mode, who in ((0o777, "group and others"), (0o1777, "group and others"), (0o770, "its group")):
        os.chmod(place, mode)  # sticky or not: anyone (or the group) may put a file in it
        assert directory_problem(place) == f"writable by {who} (mode {mode:04o})"
    os.chmod(place, 0o700)
    os.chmod(tmp_path, 0o777)  # a parent others may write: they may rename the cache away
    assert directory_problem(place).startswith(f"{tmp_path} is writable by group and others")
    os.chmod(tmp_path, 0o1777)  # sticky (as /tmp): nobody else can rename what is in it
    assert directory_problem(place) == ""
    assert directory_problem(place / "not-yet") == ""  # judged by its parents: made by us
    os.chmod(tmp_path, 0o700)


def test_class_cache_file_writable_by_group_or_a_link_is_refused(tmp_path: Path) -> None:
    good = tmp_path / "k.kernel"
    good.write_bytes(b"code")
    os.chmod(good, 0o644)
    assert read_trusted(good, 100) == b"code"
    os.chmod(good, 0o664)
    with pytest.raises(UntrustedPlace, match="writable by its group"):
        read_trusted(good, 100)
    os.chmod(good, 0o644)
    link = tmp_path / "l.kernel"
    link.symlink_to(good)  # a link may point anywhere: never followed
    with pytest.raises(UntrustedPlace, match="symbolic link"):
        read_trusted(link, 100)
    with pytest.raises(UntrustedPlace, match="larger than 3 bytes"):
        read_trusted(good, 3)
    with pytest.raises(FileNotFoundError):
        read_trusted(tmp_path / "none.kernel", 100)


@pytest.mark.skipif(NOT_ROOT, reason="giving a file to another user (uid 65534) needs root")
def test_class_cache_file_of_another_user_is_refused(tmp_path: Path) -> None:
    planted = tmp_path / "k.kernel"
    planted.write_bytes(b"code")
    os.chown(planted, 65534, 65534)
    with pytest.raises(UntrustedPlace, match="owned by uid 65534, not by this user"):
        read_trusted(planted, 100)
    place = tmp_path / "theirs"
    place.mkdir(mode=0o755)
    os.chown(place, 65534, 65534)
    assert directory_problem(place).startswith("owned by uid 65534")


# -- the header: bound to the source, toolchain and machine that made the code ----------------


def test_class_kernel_from_another_source_renamed_is_refused(filled: Path) -> None:
    path = kernel_file(filled, FUSED_KERNEL)
    header, obj = native._read(path)
    facts = native.binding(FUSED_KERNEL)
    native.check_binding(path, header, FUSED_KERNEL, facts)  # its own: taken
    other = {**header, "binding": {**header["binding"], "sources": "0" * 64}}  # older sources
    with pytest.raises(native.NativeError, match="made from other sources than this kernel's"):
        native.check_binding(path, other, FUSED_KERNEL, facts)
    for key, value in (("triple", "sparc-unknown-none"), ("cpu", "banana"), ("numba", "0.1")):
        foreign = {**header, "binding": {**header["binding"], key: value}}
        with pytest.raises(native.NativeError, match=f"made from other {key} than"):
            native.check_binding(path, foreign, FUSED_KERNEL, facts)


def test_class_shuffle_kernel_under_the_fused_loops_name_is_refused(filled: Path) -> None:
    shuffle_path = kernel_file(filled, SHUFFLE_KERNEL)
    header, _ = native._read(shuffle_path)
    facts = native.binding(FUSED_KERNEL)
    with pytest.raises(native.NativeError, match="made from other kernel, sources than"):
        native.check_binding(shuffle_path, header, FUSED_KERNEL, facts)
    fused_path = kernel_file(filled, FUSED_KERNEL)
    with pytest.raises(native.NativeError, match="made from other kernel, sources than"):
        native.check_binding(
            fused_path, native._read(fused_path)[0], SHUFFLE_KERNEL, native.binding(SHUFFLE_KERNEL)
        )
    forged = {**header, "binding": facts}  # the fused loop's binding, the shuffle's code
    with pytest.raises(native.NativeError, match="its code is not the fused-loop kernel's"):
        native.check_binding(shuffle_path, forged, FUSED_KERNEL, facts)


def test_class_planted_code_calling_other_functions_is_refused(filled: Path) -> None:
    path = kernel_file(filled, FUSED_KERNEL)
    header, _ = native._read(path)
    planted = {**header, "undefined": [*header["undefined"], "system"]}
    with pytest.raises(native.NativeError, match="it calls system, which no kernel calls"):
        native.check_binding(path, planted, FUSED_KERNEL, native.binding(FUSED_KERNEL))


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"undefined": [1, 2]}, "undefined"),  # numeric entries: a traceback before
        ({"undefined": ["sqrt; rm -rf /"]}, "undefined"),
        ({"size": "40"}, "size"),
        ({"size": True}, "size"),
        ({"binding": []}, "binding"),
        ({"symbol": None}, "symbol"),
    ],
)
def test_class_malformed_header_with_a_valid_checksum_is_refused(
    tmp_path: Path, change: dict[str, object], key: str
) -> None:
    header = {"symbol": "cfunc.x", "undefined": ["sqrt"], "binding": {}, **change}
    path = tmp_path / "k.kernel"
    data = cache_file(header, b"\x7fELF")
    if key == "size":  # the checksum fields are the case's own here
        data = native.MAGIC + json.dumps({**header, "sha256": "0" * 64}).encode() + b"\n\x7fELF"
    path.write_bytes(data)
    with pytest.raises(native.NativeError, match=f"the header is malformed \\(key '{key}'\\)"):
        native._read(path)


def test_class_malformed_header_that_is_not_an_object_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "k.kernel"
    for text, reason in ((b"[" * 60_000, "not JSON"), (b"[1, 2]", "not an object"), (b"{", "not JSON")):
        path.write_bytes(native.MAGIC + text + b"\n\x7fELF")
        with pytest.raises(native.NativeError, match=reason):
            native._read(path)
    path.write_bytes(native.MAGIC + b"{" + b" " * native.MAX_HEADER_BYTES)
    with pytest.raises(native.NativeError, match="no end within"):
        native._read(path)


# -- whole runs: a refused cache is one line, and the numbers stay right -----------------------


def test_class_planted_kernels_with_valid_checksums_are_not_run(
    filled: Path, states: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    """The shuffle kernel's file under the fused loop's name and the fused loop's under the
    shuffle's (the pairing that ended in SIGSEGV), each with its valid self-checksum."""
    cache = private_copy(filled, tmp_path / "cache")
    fused, shuffle = kernel_file(cache, FUSED_KERNEL), kernel_file(cache, SHUFFLE_KERNEL)
    fused_bytes, shuffle_bytes = fused.read_bytes(), shuffle.read_bytes()
    fused.write_bytes(shuffle_bytes)
    shuffle.write_bytes(fused_bytes)
    done = tetherdrag("batch", states[0], "--case", CASE, "--out", tmp_path / "r.h5", cache=cache)
    assert done.returncode == 0, done.stderr
    lines = errors_of(done)
    # The fused loop's file is refused; then numba is loaded, and the shuffle is compiled by it
    # (a cache file is linked only while numba is not loaded), its file rewritten.
    assert lines == [
        f"tetherdrag: ignored the kernel cache file {fused}: made from other kernel, sources than "
        "this kernel's; compiling the kernel again"
    ]
    assert_right(tmp_path / "r.h5", states[1])  # not 0.0 (the shuffle's code run as the loop)
    assert native._read(fused)[0]["binding"]["kernel"] == "fused-loop"  # compiled anew, cached
    assert native._read(shuffle)[0]["binding"]["kernel"] == "byte-shuffle"
    assert not list(cache.glob("*.part")) and not list(cache.glob(".*.part"))


def test_class_cache_directory_others_may_write_compiles_in_memory(
    filled: Path, states: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    """A world-writable sticky TETHERDRAG_CACHE_DIR (a file planted there by another user, when
    root runs the tool): nothing in it is read or written; one line per kernel says so."""
    shared = private_copy(filled, tmp_path / "shared")
    if not NOT_ROOT:
        for planted in shared.iterdir():
            os.chown(planted, 65534, 65534)
    os.chmod(shared, 0o1777)
    before = {p.name: p.read_bytes() for p in shared.iterdir()}
    done = tetherdrag("batch", states[0], "--case", CASE, "--out", tmp_path / "r.h5", cache=shared)
    assert done.returncode == 0, done.stderr
    lines = errors_of(done)
    assert lines == [
        f"tetherdrag: the kernel cache directory {shared} is not trusted (writable by group and "
        "others (mode 1777)); the kernel is compiled in memory in every run"
    ]
    assert_right(tmp_path / "r.h5", states[1])
    assert {p.name: p.read_bytes() for p in shared.iterdir()} == before  # nothing written there


def test_class_cache_file_writable_by_others_is_replaced(
    filled: Path, states: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    cache = private_copy(filled, tmp_path / "cache")
    fused = kernel_file(cache, FUSED_KERNEL)
    os.chmod(fused, 0o666)
    done = tetherdrag("batch", states[0], "--case", CASE, "--out", tmp_path / "r.h5", cache=cache)
    assert done.returncode == 0, done.stderr
    assert errors_of(done) == [
        f"tetherdrag: ignored the kernel cache file {fused}: writable by group and others (mode 0666); "
        "compiling the kernel again"
    ]
    assert_right(tmp_path / "r.h5", states[1])
    assert stat.S_IMODE(fused.stat().st_mode) == native.CACHE_FILE_MODE  # ours now


def test_a_cache_file_is_never_group_writable_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o002)
    try:
        written = native._write([tmp_path / "new"], "k.kernel", {"size": 1}, b"x")
    finally:
        os.umask(old)
    assert written is not None
    assert stat.S_IMODE(written.stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "new").stat().st_mode) == 0o755
    os.chmod(tmp_path / "new", 0o777)
    assert native._write([tmp_path / "new"], "k.kernel", {"size": 1}, b"x") is None  # not trusted


# -- numba's environment: its complaints are one line, and a numba that cannot compile is the
# numpy path -------------------------------------------------------------------------------------


def test_class_numba_environment_banana_is_one_line(
    states: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    done = tetherdrag(
        "batch", states[0], "--case", CASE, "--out", tmp_path / "r.h5", cache=tmp_path / "c", NUMBA_OPT="banana"
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = errors_of(done)
    assert len(lines) == 1 and "Traceback" not in done.stderr, lines
    assert lines[0].startswith("tetherdrag: numba: Environment variable 'NUMBA_OPT' is defined but")
    assert_right(tmp_path / "r.h5", states[1])


@pytest.mark.parametrize(
    ("variable", "value", "first"),
    [
        ("NUMBA_LOOP_VECTORIZE", "banana", "tetherdrag: numba: Environment variable 'NUMBA_LOOP_VECTORIZE'"),
        ("NUMBA_CPU_FEATURES", "banana", "tetherdrag: NUMBA_CPU_FEATURES='banana' is not a list of +feature"),
    ],
)
def test_class_numba_environment_other_variables_are_one_line(
    states: tuple[Path, dict[str, np.ndarray]], tmp_path: Path, variable: str, value: str, first: str
) -> None:
    """The same class as ``NUMBA_OPT=banana`` with other variables: a value numba cannot parse is
    one line (numba ignores it); a feature list LLVM cannot parse stopped the process with
    SIGABRT, and is now one line and the numpy path."""
    done = tetherdrag(
        "batch", states[0], "--case", CASE, "--out", tmp_path / "r.h5", cache=tmp_path / "c", **{variable: value}
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = errors_of(done)
    assert len(lines) == 1 and lines[0].startswith(first) and "Traceback" not in done.stderr, lines
    assert_right(tmp_path / "r.h5", states[1])


def test_class_numba_that_cannot_compile_is_the_numpy_path(
    states: tuple[Path, dict[str, np.ndarray]], tmp_path: Path
) -> None:
    done = tetherdrag(
        "batch", states[0], "--case", CASE, "--out", tmp_path / "r.h5", cache=tmp_path / "c", NUMBA_DISABLE_JIT="1"
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = errors_of(done)
    assert "Traceback" not in done.stderr
    assert lines and all(line.startswith("tetherdrag: numba cannot compile the") for line in lines), lines
    assert "numpy kernel" in done.stderr  # the run's summary says which path computed it
    assert_right(tmp_path / "r.h5", states[1])


def test_kernel_unavailable_is_an_import_error() -> None:
    assert issubclass(native.KernelUnavailable, ImportError)
    assert sys.modules["tetherdrag_cli.system.compiled"] is native
