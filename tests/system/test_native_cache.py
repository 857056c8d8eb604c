"""The compiled kernels' cache files (system/compiled.py) in this process: where they go, and
what happens when a directory refuses them.

tests/system/test_native.py runs the loads in processes of their own; here the helpers that
need no fresh process. Expected values follow the module's documentation: the cache directory
is ``TETHERDRAG_CACHE_DIR`` if set, else ``__pycache__`` beside the kernel's module, else
``~/.cache/tetherdrag``; a file is written atomically in the first directory that takes it
(``None`` if none takes it); a missing package file adds nothing (``b""``) to the key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tetherdrag_cli.physics.fast import FUSED_KERNEL
from tetherdrag_cli.system import compiled as native


def test_cache_directories(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(native.CACHE_VARIABLE, str(tmp_path))
    assert native.cache_directories(FUSED_KERNEL) == [tmp_path]
    monkeypatch.delenv(native.CACHE_VARIABLE)
    import tetherdrag_cli.physics.fast_kernel as kernel_module

    beside = Path(kernel_module.__file__).parent / "__pycache__"
    assert native.cache_directories(FUSED_KERNEL) == [beside, Path.home() / ".cache" / "tetherdrag"]


def test_missing_sources_and_package_files() -> None:
    with pytest.raises(native.NativeError, match="module tetherdrag_cli.no_such_module not found"):
        native._source_path("tetherdrag_cli.no_such_module")
    assert native._package_file("no_such_package_here", "_version.py") == b""
    assert native._package_file("numpy", "no-such-file.py") == b""


def test_write_goes_to_the_first_directory_that_takes_it(tmp_path: Path) -> None:
    header = {"size": 3, "sha256": "x"}
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")  # mkdir refuses: the next directory is tried
    taken = tmp_path / "busy"
    (taken / "k.kernel").mkdir(parents=True)  # the rename onto a non-empty directory fails
    (taken / "k.kernel" / "inside").write_text("")
    free = tmp_path / "free"
    written = native._write([blocked / "cache", taken, free], "k.kernel", header, b"abc")
    assert written == free / "k.kernel"
    assert sorted(p.name for p in taken.iterdir()) == ["k.kernel"]  # its temporary file removed
    assert written.read_bytes().startswith(native.MAGIC) and written.read_bytes().endswith(b"\nabc")
    assert native._write([blocked / "cache"], "k.kernel", header, b"abc") is None


def test_a_loaded_kernel_is_loaded_once() -> None:
    pytest.importorskip("numba")
    assert native.load(FUSED_KERNEL) is native.load(FUSED_KERNEL)


def test_pointer_wants_contiguous_arrays() -> None:
    a = np.zeros((4, 3))
    assert native.pointer(a) == a.ctypes.data
    with pytest.raises(ValueError, match="C-contiguous"):
        native.pointer(a[:, 1])
