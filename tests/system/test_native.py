"""The compiled kernels' cache (system/compiled.py): numba compiles once, llvmlite loads later.

The oracle of every number is the generic numpy path (``fast.numpy_forces``), which shares no
code with the compiled loop; the byte shuffle's is numpy's transpose. Processes of their own
run the loads, so that numba is not imported before the cache is read (as in the command line).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import python_code

from tetherdrag_cli.system import compiled as native

pytest.importorskip("numba")

# Runs in a fresh process: loads both kernels, checks them against numpy, prints what happened.
PROBE = r"""
import json, sys
import numpy as np
from tetherdrag_cli.physics import fast
from tetherdrag_cli.physics.models import ModelOptions
from tetherdrag_cli.system import compiled as native
from tetherdrag_cli.physics.environment import Environment, PowerWind, UniformAir
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.io import hdf5_codec
env = Environment(PowerWind(10.0, 10.0, 0.15), UniformAir(1.225), ConstantDragCoefficient(1.0))
rng = np.random.default_rng(7)
m = 301  # not a multiple of the block of 64 states
s = SegmentStates.from_arrays(
    rng.normal(size=(m, 3)) * 20 + [0, 0, 300], rng.normal(size=(m, 3)) * 20 + [0, 0, 250],
    rng.normal(size=(m, 3)) * 30, rng.normal(size=(m, 3)), 0.003)
loop = fast.compiled_loop()
numba_before = "numba" in sys.modules
fused = fast.model_forces(s, env, 10)
plain = fast.numpy_forces(s, env, ModelOptions(10))
worst = max(
    float(np.max(np.abs(fused[k].get(q) - plain[k].get(q))) / np.max(np.abs(plain[k].total)))
    for k in fused for q in ("total", "moment", "upper", "lower"))
assert hdf5_codec.use_compiled_shuffle()
data = rng.normal(size=1001)
shuffled = hdf5_codec.shuffle_bytes(data)
same_shuffle = bool(np.array_equal(shuffled, data.view(np.uint8).reshape(-1, 8).T.reshape(-1))
    and np.array_equal(hdf5_codec.unshuffle_bytes(shuffled, data.dtype), data))
loaded = native._LOADED
print(json.dumps({
    "fused": loaded["fused-loop"].source, "shuffle": loaded["byte-shuffle"].source,
    "numba_imported": numba_before, "worst": worst, "same_shuffle": same_shuffle,
    "path": str(loaded["fused-loop"].path)}))
"""


def probe(cache: Path | str) -> dict[str, object]:
    env = dict(os.environ, TETHERDRAG_CACHE_DIR=str(cache))
    env.pop("TETHERDRAG_NO_NUMBA", None)
    command = python_code(PROBE)
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def filled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object], dict[str, object]]:
    """A cache directory filled by a first process, and what a first and a second process saw."""
    cache = tmp_path_factory.mktemp("kernels")
    first = probe(cache)
    second = probe(cache)
    return cache, first, second


def test_first_process_compiles_and_caches(filled: tuple[Path, dict[str, object], dict[str, object]]) -> None:
    cache, first, _ = filled
    assert first["fused"] == "compiled" and first["shuffle"] == "compiled"
    names = sorted(p.name for p in cache.iterdir())
    assert len(names) == 2 and all(n.endswith(".kernel") for n in names), names
    assert {n.split("-")[0] for n in names} == {"fused", "byte"}
    assert (os.stat(cache / names[0]).st_mode & 0o777) == 0o644


def test_later_process_loads_without_numba(filled: tuple[Path, dict[str, object], dict[str, object]]) -> None:
    _, first, second = filled
    assert second["fused"] == "cache" and second["shuffle"] == "cache"
    assert second["numba_imported"] is False
    # The same machine code as numba's: equal to the numpy path to round-off, like the first's.
    assert second["worst"] == first["worst"]
    assert float(second["worst"]) < 1e-14  # type: ignore[arg-type]
    assert second["same_shuffle"] is True and first["same_shuffle"] is True


def test_damaged_cache_file_is_recompiled(
    filled: tuple[Path, dict[str, object], dict[str, object]], tmp_path: Path
) -> None:
    cache, _, _ = filled
    for source in cache.iterdir():
        data = bytearray(source.read_bytes())
        data[-100] ^= 0xFF  # one byte of the object code
        (tmp_path / source.name).write_bytes(bytes(data))
    seen = probe(tmp_path)
    assert seen["fused"] == "compiled" and float(seen["worst"]) < 1e-14  # type: ignore[arg-type]
    header, _ = native._read(Path(str(seen["path"])))  # rewritten whole
    assert header["binding"]["kernel"] == "fused-loop"


def test_unwritable_cache_still_computes(tmp_path: Path) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    seen = probe(blocked / "cache")
    assert seen["fused"] == "compiled" and seen["path"] == "None"
    assert float(seen["worst"]) < 1e-14  # type: ignore[arg-type]


def test_read_refuses_foreign_and_damaged_files(tmp_path: Path) -> None:
    foreign = tmp_path / "a.kernel"
    foreign.write_bytes(b"\x7fELF not ours")
    with pytest.raises(native.NativeError, match="not a kernel cache file"):
        native._read(foreign)
    obj = b"\x01\x02\x03"
    header = {"symbol": "cfunc.x", "undefined": [], "binding": {}, "size": 4, "sha256": "0" * 64}
    damaged = tmp_path / "b.kernel"
    damaged.write_bytes(native.MAGIC + json.dumps(header).encode() + b"\n" + obj)
    with pytest.raises(native.NativeError, match="damaged"):
        native._read(damaged)


def test_link_refused_while_numba_is_loaded() -> None:
    import numba  # noqa: F401  # binding numba's runtime symbols to abort would override numba's

    with pytest.raises(native.NativeError, match="numba is loaded"):
        native.link({"undefined": [], "symbol": "x", "triple": ""}, b"", ())


def test_only_unreached_runtime_symbols_are_bound() -> None:
    assert native._address("PyErr_Clear") != 0  # Python's C API: the real function
    assert native._address("numba_do_raise") == native._symbol_address(
        __import__("ctypes").CDLL(None), "abort"
    )
    with pytest.raises(native.NativeError, match="numba's runtime"):
        native._address("NRT_MemInfo_alloc_aligned")  # a kernel that allocates
    with pytest.raises(native.NativeError, match="not found"):
        native._address("no_such_symbol_anywhere")


def test_undefined_symbols_of_llvm_text() -> None:
    text = "\n".join(
        [
            "declare void @NRT_Free(ptr)",
            'declare i32 @"numba_gil_ensure"()',
            "declare double @llvm.sqrt.f64(double)",
            "@PyExc_RuntimeError = external global i8",
            "define void @f() {",
        ]
    )
    assert native._undefined_symbols(text) == ["NRT_Free", "PyExc_RuntimeError", "numba_gil_ensure"]


def test_kernels_record_only_known_symbols(filled: tuple[Path, dict[str, object], dict[str, object]]) -> None:
    cache, _, _ = filled
    for path in cache.iterdir():
        header, _ = native._read(path)
        runtime = {n for n in header["undefined"] if n.startswith(native.RUNTIME_PREFIXES)}
        assert runtime <= native.RUNTIME_UNREACHED, runtime


def test_stale_files_are_removed(tmp_path: Path) -> None:
    for name in ("fused-loop-old.kernel", "fused-loop-new.kernel", "byte-shuffle-old.kernel"):
        (tmp_path / name).write_bytes(b"")
    native._remove_stale(tmp_path, "fused-loop", "fused-loop-new.kernel")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["byte-shuffle-old.kernel", "fused-loop-new.kernel"]


def test_scratch_sizes_agree() -> None:
    from tetherdrag_cli.physics import fast, fast_kernel

    assert (fast.KERNEL_BLOCK, fast.KERNEL_SCRATCH_ROWS) == (fast_kernel.BLOCK, fast_kernel.SCRATCH_ROWS)


def test_key_follows_the_sources_and_the_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    from tetherdrag_cli.physics.fast import FUSED_KERNEL

    key = native.cache_key(FUSED_KERNEL)
    assert key == native.cache_key(FUSED_KERNEL) and len(key) == 32
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert native.cache_key(FUSED_KERNEL) != key


def test_caller_checks_shapes() -> None:
    from tetherdrag_cli.physics import fast

    calls: list[tuple[object, ...]] = []
    loop = fast._caller(lambda *a: calls.append(a))
    q = np.zeros((2, 3))
    args = [q, q, q, q, np.zeros(2), 1, np.zeros(4), np.zeros(3), 1.0, 1.0, np.zeros(1), np.ones(1)]
    good = [*args, 1e-6, 0, np.ones(3, dtype=np.int64), np.zeros((3, 4, 2, 3)), np.zeros((2, 2, 3))]
    loop(*good)
    assert len(calls) == 1 and calls[0][0] == 2
    bad = list(good)
    bad[15] = np.zeros((3, 4, 1, 3))  # out for one state, not two
    with pytest.raises(ValueError, match="not"):
        loop(*bad)
    with pytest.raises(ValueError, match="want"):
        loop(*good[:14], np.ones(3), *good[15:])


def test_read_refuses_what_is_not_a_regular_file(tmp_path: Path) -> None:
    # A FIFO where a cache file should be would block a plain read forever.
    fifo = tmp_path / "fused-loop-x.kernel"
    os.mkfifo(fifo)
    with pytest.raises(native.NativeError, match="regular file"):
        native._read(fifo)
    with pytest.raises(native.NativeError, match="regular file"):
        native._read(tmp_path)


# Runs in a fresh process: with argv[1] (a numba version) the loader sees that version; prints
# where the kernels came from and the bits of the forces and of a shuffle on a few states.
VERSIONED = r"""
import json, sys
import numpy as np
from tetherdrag_cli.system import compiled
real_version = compiled.installed_version
if sys.argv[1]:
    compiled.installed_version = lambda package: sys.argv[1] if package == "numba" else real_version(package)
from tetherdrag_cli.physics import fast
from tetherdrag_cli.physics.environment import Environment, LogWind, UniformAir
from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
from tetherdrag_cli.physics.segment import SegmentStates
from tetherdrag_cli.io import hdf5_codec
env = Environment(LogWind(8.0, 100.0, 0.1), UniformAir(1.225), ConstantDragCoefficient(1.1))
rng = np.random.default_rng(3)
m = 5
s = SegmentStates.from_arrays(
    rng.normal(size=(m, 3)) * 20 + [100, 0, 300], np.zeros((m, 3)), rng.normal(size=(m, 3)) * 30,
    np.zeros((m, 3)), 0.01)
forces = fast.model_forces(s, env, 12)
assert hdf5_codec.use_compiled_shuffle()
shuffled = hdf5_codec.shuffle_bytes(rng.normal(size=99))
print(json.dumps({
    "fused": compiled._LOADED["fused-loop"].source, "shuffle": compiled._LOADED["byte-shuffle"].source,
    "forces": {k: [np.asarray(forces[k].get(q)).tobytes().hex() for q in ("total", "moment", "upper", "lower")]
               for k in sorted(forces)},
    "shuffled": shuffled.tobytes().hex()}))
"""


def _versioned(cache: Path, numba_version: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, TETHERDRAG_CACHE_DIR=str(cache))
    env.pop("TETHERDRAG_NO_NUMBA", None)
    command = python_code(VERSIONED, numba_version)
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)


def test_an_untested_numba_falls_back_to_numba_with_one_line_and_the_same_bits(
    filled: tuple[Path, dict[str, object], dict[str, object]], tmp_path: Path
) -> None:
    # The oracle: the normal path (the object code linked from the cache the fixture filled);
    # numba's own machine code of the same kernels must give the same bits.
    cache, _, _ = filled
    normal = _versioned(cache, "")
    assert normal.returncode == 0 and normal.stderr == "", normal.stderr
    untested = _versioned(tmp_path, "0.70.0")
    assert untested.returncode == 0, untested.stderr
    # The range is TESTED_NUMBA's first and last (major, minor): 0.59 and 0.68.
    assert untested.stderr.splitlines() == [
        "tetherdrag: numba 0.70.0 is outside the tested range 0.59-0.68; "
        "using numba's own compiled code (slower start)"
    ]
    seen, expected = json.loads(untested.stdout), json.loads(normal.stdout)
    assert expected["fused"] == "cache" and expected["shuffle"] == "cache"
    assert seen["fused"] == "numba" and seen["shuffle"] == "numba"
    assert seen["forces"] == expected["forces"] and seen["shuffled"] == expected["shuffled"]
    assert list(tmp_path.iterdir()) == []  # no object code taken from numba, none cached


def test_the_tested_range_is_read_without_importing_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    from importlib import metadata

    # The oracle: the installed distributions' metadata.
    assert native.installed_version("numba") == metadata.version("numba")
    assert native.installed_version("llvmlite") == metadata.version("llvmlite")
    assert native.installed_version("no_such_package_here") == ""
    assert native.untested_versions() == ""  # the versions installed here are the tested ones
    versions = {"numba": "0.68.9", "llvmlite": "0.51.0rc1"}
    monkeypatch.setattr(native, "installed_version", lambda package: versions[package])
    assert native.untested_versions() == (
        "tetherdrag: llvmlite 0.51.0rc1 is outside the tested range 0.42-0.50; "
        "using numba's own compiled code (slower start)"
    )
    versions["numba"] = "0.58.1"
    assert native.untested_versions().startswith("tetherdrag: numba 0.58.1 is outside")


# Runs `tetherdrag ARGS` in a fresh process whose loader sees numba as version 0.70.0.
UNTESTED_RUN = r"""
import sys
from tetherdrag_cli.system import compiled
real_version = compiled.installed_version
compiled.installed_version = lambda package: "0.70.0" if package == "numba" else real_version(package)
from tetherdrag_cli.cli import main
sys.argv = ["tetherdrag", *sys.argv[1:]]
main()
"""


def test_an_untested_numba_is_said_once_by_a_run_with_workers(tmp_path: Path) -> None:
    # Two worker processes each load the kernels through numba; the parent says it once before
    # it forks them (the line of the test above), and the results are those of one worker.
    from tetherdrag_cli.studies.batch import write_example

    states = write_example(tmp_path / "s.h5", 3000)
    case = str(Path(__file__).resolve().parents[2] / "cases" / "crosswind-main-tether.toml")
    env = dict(os.environ, TETHERDRAG_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("TETHERDRAG_NO_NUMBA", None)
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"r{workers}.h5"
        args = [
            "batch",
            str(states),
            "--case",
            case,
            "--out",
            str(out),
            "--workers",
            workers,
            "--chunk-size",
            "1000",
        ]
        done = subprocess.run(
            python_code(UNTESTED_RUN, *args), capture_output=True, text=True, env=env, timeout=600
        )
        assert done.returncode == 0, done.stderr
        said = [line for line in done.stderr.splitlines() if "outside the tested range" in line]
        assert said == [
            "tetherdrag: numba 0.70.0 is outside the tested range 0.59-0.68; "
            "using numba's own compiled code (slower start)"
        ], done.stderr
        runs[workers] = out
    import h5py

    with h5py.File(runs["1"]) as one, h5py.File(runs["2"]) as two:
        assert np.array_equal(one["results/multi/upper"][()], two["results/multi/upper"][()])
