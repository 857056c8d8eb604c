"""Compiled kernels without importing numba: numba compiles once, llvmlite loads the machine code.

``import numba`` costs about 0.4 s of Python (GIL-bound) in every process, and numba's own cache
loads through it; that was a third of a whole ``tetherdrag batch`` run of a million states. A
kernel here is a numba ``cfunc`` (a C function of pointers and numbers) that allocates
nothing. The first process that needs it imports numba, compiles it, and writes its object
code to a cache file; every later process reads that file and links it with llvmlite's MCJIT
(``llvmlite.binding``: about 0.05 s), then calls it through :mod:`ctypes`, which releases the
GIL for the call. The numbers are the same machine code's either way.

The cache file's name holds a key of everything the machine code depends on: the source files
of the kernel and of this module, the numba and llvmlite versions, the Python version, the host
CPU's name and features as LLVM sees them, and numba's ``NUMBA_CPU_NAME`` and
``NUMBA_CPU_FEATURES``. The file records the object's symbol, its SHA-256, and the external
symbols it refers to. Those are resolved in the process (Python's C API, the C library), except
numba's runtime helpers (``numba_*``, ``NRT_*``): a kernel that allocates nothing reaches them
only on paths that raise a Python exception, which these kernels do not have, so they are bound
to ``abort`` (a kernel that did reach one would stop the process, never return a wrong number).
Anything unexpected (a symbol not found, a corrupt or foreign file, a link error) means the
kernel comes from numba itself, compiled or loaded from numba's cache, as before.

The object code is taken from numba's internals (``_library``, ``serialize_using_object_code``,
its LLVM text), which numba does not promise to keep: this is done only with the numba and
llvmlite versions it was tested with (:data:`TESTED_NUMBA`, :data:`TESTED_LLVMLITE`, the bounds
of ``pyproject.toml``). With any other, one line on stderr says so and every kernel is numba's
own compiled ``cfunc`` (its ``address``): the same numbers, a slower start.

Where the kernels are cached: ``TETHERDRAG_CACHE_DIR`` if set, else ``__pycache__`` beside the
kernel's module if it can be written (numba's choice), else ``~/.cache/tetherdrag``.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib
import importlib.util
import json
import os
import platform
import re
import stat
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .files import write_atomically

#: First bytes of a cache file (the format's version is part of it).
MAGIC = b"tetherdrag-native 1\n"
#: Environment variable naming the cache directory.
CACHE_VARIABLE = "TETHERDRAG_CACHE_DIR"
#: Prefixes of numba's runtime symbols (bound to ``abort`` when a kernel is linked here).
RUNTIME_PREFIXES = ("numba_", "NRT_")
#: The runtime symbols a kernel that allocates nothing refers to: the cfunc wrapper's path for a
#: raised exception, and the release of an array's memory when its last reference goes (arrays
#: made by ``carray`` own none). Any other (``NRT_MemInfo_alloc``, a kernel that allocates)
#: means numba's own machine code is used instead.
RUNTIME_UNREACHED = frozenset(
    {
        "NRT_Free",
        "NRT_MemInfo_call_dtor",
        "numba_do_raise",
        "numba_gil_ensure",
        "numba_gil_release",
        "numba_runtime_build_excinfo_struct",
        "numba_unpickle",
    }
)
#: Environment variables of numba's code generation (part of the key).
CODEGEN_VARIABLES = ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_OPT")
#: The (major, minor) versions of numba and llvmlite whose internals this module was tested
#: with, first and last (``pyproject.toml`` bounds them alike); outside, numba's own code is used.
TESTED_NUMBA = ((0, 59), (0, 68))
TESTED_LLVMLITE = ((0, 42), (0, 50))


class NativeError(Exception):
    """A kernel's machine code could not be cached or loaded (the caller falls back to numba)."""


@dataclass(frozen=True)
class KernelSpec:
    """What a native kernel is and how numba builds it.

    Parameters
    ----------
    name : str
        The cache file's stem.
    module : str
        The module (absolute name) whose function ``builder`` returns the numba ``cfunc``;
        its source file is part of the key, and so are those of ``depends``.
    builder : str
        The name of that function (it imports numba).
    argtypes : sequence
        The C argument types (:mod:`ctypes`) of the function; it returns nothing.
    depends : sequence of str
        Other modules whose source the kernel compiles.
    """

    name: str
    module: str
    builder: str
    argtypes: tuple[Any, ...]
    depends: tuple[str, ...] = ()


@dataclass
class LoadedKernel:
    """A kernel ready to call: the ctypes function, and where its machine code came from."""

    function: Callable[..., None]
    source: str  # "cache" (llvmlite), "compiled" (numba, then cached) or "numba" (fallback)
    path: Path | None
    keep: Any = None  # the engine or numba object that owns the machine code


_LOCK = threading.Lock()
_LOADED: dict[str, LoadedKernel] = {}


def _source_path(module: str) -> Path:
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise NativeError(f"module {module} not found")
    return Path(spec.origin)


def _package_file(package: str, name: str) -> bytes:
    """A file of an installed package, read without importing the package (b"" if absent)."""
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        return b""
    try:
        return (Path(spec.origin).parent / name).read_bytes()
    except OSError:
        return b""


#: The version in a package's ``_version.py`` (versioneer's, as numba and llvmlite write it).
_VERSION_TEXT = re.compile(r"""(?:["']version["']\s*:|version_version\s*=)\s*["']([^"']+)["']""")


def installed_version(package: str) -> str:
    """The installed version of ``package`` (numba, llvmlite), read without importing it from its
    ``_version.py`` (about 30 ms less than :mod:`importlib.metadata`, which is the fallback);
    ``""`` if it is not installed."""
    found = _VERSION_TEXT.search(_package_file(package, "_version.py").decode("utf-8", "replace"))
    if found:
        return found.group(1)
    from importlib import metadata

    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return ""


def _major_minor(version: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", version)[:2])


def untested_versions() -> str:
    """The line to print when the installed numba or llvmlite is outside the tested range (``""``
    when both are inside it: then object code is linked as the module's notes say).

    Examples
    --------
    >>> untested_versions()
    ''
    """
    for package, (first, last) in (("numba", TESTED_NUMBA), ("llvmlite", TESTED_LLVMLITE)):
        version = installed_version(package)
        if version and not first <= _major_minor(version) <= last:
            tested = f"{first[0]}.{first[1]}-{last[0]}.{last[1]}"
            return (
                f"tetherdrag: {package} {version} is outside the tested range {tested}; "
                "using numba's own compiled code (slower start)"
            )
    return ""


def _llvm() -> Any:
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    return llvm


def cache_key(spec: KernelSpec) -> str:
    """The hex key of everything ``spec``'s machine code depends on (see the module's notes)."""
    llvm = _llvm()
    digest = hashlib.sha256(MAGIC)
    for module in (spec.module, *spec.depends, __name__):
        digest.update(_source_path(module).read_bytes())
    digest.update(_package_file("numba", "_version.py"))
    digest.update(_package_file("llvmlite", "_version.py"))
    facts = [
        sys.version,
        platform.machine(),
        sys.byteorder,
        llvm.get_host_cpu_name(),
        llvm.get_host_cpu_features().flatten(),
        llvm.get_process_triple(),
        *(os.environ.get(v, "") for v in CODEGEN_VARIABLES),
    ]
    digest.update("\0".join(facts).encode())
    return digest.hexdigest()[:32]


def cache_directories(spec: KernelSpec) -> list[Path]:
    """Where ``spec``'s cache file may live, in the order tried."""
    given = os.environ.get(CACHE_VARIABLE, "")
    if given:
        return [Path(given)]
    beside = _source_path(spec.module).parent / "__pycache__"
    return [beside, Path.home() / ".cache" / "tetherdrag"]


#: Largest cache file read (the kernels' objects are about 40 KB).
MAX_CACHE_BYTES = 16 << 20


def _read(path: Path) -> tuple[dict[str, Any], bytes]:
    info = path.stat()
    if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_CACHE_BYTES:
        raise NativeError(f"{path}: not a regular file of at most {MAX_CACHE_BYTES} bytes")
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise NativeError(f"{path}: not a kernel cache file")
    header_end = data.index(b"\n", len(MAGIC))
    header = json.loads(data[len(MAGIC) : header_end])
    obj = data[header_end + 1 :]
    if len(obj) != header["size"] or hashlib.sha256(obj).hexdigest() != header["sha256"]:
        raise NativeError(f"{path}: the object code is damaged")
    return header, obj


def _write(directories: Sequence[Path], name: str, header: dict[str, Any], obj: bytes) -> Path | None:
    """Write the cache file atomically (:func:`~tetherdrag_cli.system.files.write_atomically`,
    mode 0644 under the usual umask) in the first directory that takes it (None if none)."""
    payload = MAGIC + json.dumps(header, sort_keys=True).encode() + b"\n" + obj
    for directory in directories:
        try:
            return write_atomically(directory / name, payload)
        except OSError:
            continue
    return None


def _address(name: str) -> int:
    """The address of an external symbol of a kernel in this process."""
    if name.startswith(RUNTIME_PREFIXES):
        if name not in RUNTIME_UNREACHED:
            raise NativeError(f"the kernel needs numba's runtime ({name})")
        return _symbol_address(ctypes.CDLL(None), "abort")
    return _symbol_address(ctypes.CDLL(None), name)


def _symbol_address(library: Any, name: str) -> int:
    try:
        return ctypes.addressof(ctypes.c_char.in_dll(library, name))
    except ValueError:
        raise NativeError(f"symbol {name} not found in this process") from None


def link(header: dict[str, Any], obj: bytes, argtypes: Sequence[Any]) -> tuple[Callable[..., None], Any]:
    """Link object code with llvmlite; returns the ctypes function and the engine owning it.

    Refused (``NativeError``) while numba is imported in this process: binding its runtime
    helpers to ``abort`` would then override numba's own (numba binds them again on import, so
    the other order is safe).
    """
    if "numba" in sys.modules:
        raise NativeError("numba is loaded: its runtime symbols are not rebound")
    llvm = _llvm()
    resolved = {name: _address(name) for name in header["undefined"]}
    target = llvm.Target.from_triple(header["triple"])
    machine = target.create_target_machine(
        cpu=llvm.get_host_cpu_name(),
        features=llvm.get_host_cpu_features().flatten(),
        codemodel="jitdefault",
    )
    engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), machine)
    for name, address in resolved.items():
        llvm.add_symbol(name, address)
    try:
        engine.add_object_file(llvm.ObjectFileRef.from_data(obj))
        engine.finalize_object()
        address = engine.get_function_address(header["symbol"])
    except Exception as exc:  # pragma: no cover - LLVM's own errors
        raise NativeError(f"link: {exc}") from None
    if not address:
        raise NativeError(f"symbol {header['symbol']} not in the object code")
    function = ctypes.CFUNCTYPE(None, *argtypes)(address)
    return function, engine


def _undefined_symbols(llvm_text: str) -> list[str]:
    """The external functions and globals an LLVM module refers to (intrinsics excepted)."""
    names = []
    for line in llvm_text.splitlines():
        if line.startswith("declare"):
            at = line.find("@")
            name = line[at + 1 : line.index("(", at)].strip('"')
        elif " = external " in line and line.startswith("@"):
            name = line[1 : line.index(" = ")].strip('"')
        else:
            continue
        if not name.startswith("llvm."):
            names.append(name)
    return sorted(set(names))


def compile_kernel(spec: KernelSpec) -> Any:
    """Compile ``spec`` with numba (imports it); returns the numba ``cfunc``."""
    module = importlib.import_module(spec.module)
    return getattr(module, spec.builder)()


def object_code(spec: KernelSpec, function: Any) -> tuple[dict[str, Any], bytes]:
    """The cache header and the object code of a numba ``cfunc`` compiled in this process."""
    library = function._library
    _name, kind, data = library.serialize_using_object_code()
    if kind != "object":  # pragma: no cover - numba's format
        raise NativeError(f"numba gave {kind!r}, not object code")
    obj = bytes(data[0])
    import llvmlite.binding as llvm

    header = {
        "symbol": function.native_name,
        "undefined": _undefined_symbols(library.get_llvm_str()),
        "size": len(obj),
        "sha256": hashlib.sha256(obj).hexdigest(),
        "triple": llvm.get_process_triple(),
        "kernel": spec.name,
    }
    return header, obj


def _remove_stale(directory: Path, name: str, keep: str) -> None:
    """Remove the cache files of kernel ``name`` with other keys (sources or machine changed)."""
    for old in directory.glob(f"{name}-*.kernel"):
        if old.name != keep:
            old.unlink(missing_ok=True)


def say_untested_versions() -> bool:
    """Say on stderr, once per process, that the installed numba or llvmlite is untested (the
    line of :func:`untested_versions`); whether they are. A parent calls it before it forks its
    workers, so that a run says it once, not once per worker."""
    line = untested_versions()
    if line and not _WARNED:
        _WARNED.append(True)
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    return bool(line)


def _numba_only(spec: KernelSpec) -> LoadedKernel:
    """``spec``'s kernel as numba compiles it, without its object code cached or linked here (an
    untested numba or llvmlite); says so on stderr, once per process."""
    say_untested_versions()
    compiled = compile_kernel(spec)
    function = ctypes.CFUNCTYPE(None, *spec.argtypes)(compiled.address)
    return LoadedKernel(function, "numba", None, compiled)


_WARNED: list[bool] = []


def load(spec: KernelSpec) -> LoadedKernel:
    """``spec``'s kernel: from the cache file by llvmlite if there is one (numba not imported),
    else compiled by numba and cached; with an untested numba or llvmlite, numba's own compiled
    code. Raises ``ImportError`` if numba is needed and missing."""
    with _LOCK:
        if spec.name in _LOADED:
            return _LOADED[spec.name]
        if untested_versions():
            _LOADED[spec.name] = _numba_only(spec)
            return _LOADED[spec.name]
        try:
            key = cache_key(spec)
        except (ImportError, NativeError, OSError):  # pragma: no cover - no llvmlite, no source
            key = ""
        filename = f"{spec.name}-{key}.kernel"
        directories = cache_directories(spec) if key else []
        for directory in directories:
            path = directory / filename
            try:
                header, obj = _read(path)
                function, engine = link(header, obj, spec.argtypes)
            except (OSError, ValueError, KeyError, TypeError, NativeError):
                continue
            _LOADED[spec.name] = LoadedKernel(function, "cache", path, engine)
            return _LOADED[spec.name]
        compiled = compile_kernel(spec)
        written: Path | None = None
        if key:
            try:
                header, obj = object_code(spec, compiled)
                written = _write(directories, filename, header, obj)
                if written is not None:
                    _remove_stale(written.parent, spec.name, filename)
            except (NativeError, RuntimeError, AttributeError, OSError):  # pragma: no cover
                written = None  # numba's internals differ: the kernel works, uncached
        # numba is imported now, so its own machine code is used in this process.
        function = ctypes.CFUNCTYPE(None, *spec.argtypes)(compiled.address)
        _LOADED[spec.name] = LoadedKernel(function, "compiled", written, compiled)
        return _LOADED[spec.name]


def pointer(array: Any) -> int:
    """The address of a C-contiguous numpy array's data (checked)."""
    if not array.flags.c_contiguous:
        raise ValueError("a kernel's arrays must be C-contiguous")
    return int(array.ctypes.data)
