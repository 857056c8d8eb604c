"""The coverage gate of ``make test``: every library module on its own, then their total.

Run after ``pytest --cov=tetherdrag_cli`` (which leaves ``.coverage`` in the working directory)::

    python tests/coverage_gate.py [--all] [DATA_FILE]

Every module of the library layers (:data:`GATED`, found on disk, so that a module no test
imports counts as 0 %) must have at least :data:`MODULE_MINIMUM` % of its lines run, and all of
them together at least :data:`TOTAL_MINIMUM` %. A gate on the total alone lets one module fall
to 94 % behind the others' 99 %. Each failing module is printed with its missing lines, and the
exit status is 1; ``--all`` prints every module's figure.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The library layers held to the gate (the command line and the figures are tested through the
#: commands, not gated). A new library package belongs here; ``system`` (files and the
#: compiled-kernel loader, where a branch has it) is gated as soon as it exists.
GATED = ("tetherdrag_cli/physics", "tetherdrag_cli/io", "tetherdrag_cli/studies", "tetherdrag_cli/system")
#: Lines run, per module [%].
MODULE_MINIMUM = 90.0
#: Lines run, all gated modules together [%].
TOTAL_MINIMUM = 95.0
#: Modules left out, each with its reason.
EXCLUDED = {
    "tetherdrag_cli/physics/fast_kernel.py": (
        "numba compiles its functions, so their lines run as machine code that coverage.py does not "
        "see; its numbers are held to the numpy path's by tests/physics/test_fast.py"
    ),
    "tetherdrag_cli/io/shuffle_kernel.py": (
        "numba compiles it, as fast_kernel.py; its bytes are held to numpy's transpose by "
        "tests/io/test_batch_io.py and tests/physics/test_native.py"
    ),
}


def gated_modules(root: Path = ROOT) -> list[str]:
    """The gated modules' paths relative to ``root``, sorted, without :data:`EXCLUDED`."""
    found = (p.relative_to(root).as_posix() for layer in GATED for p in (root / layer).rglob("*.py"))
    return sorted(path for path in found if path not in EXCLUDED)


def line_counts(data_file: Path, modules: list[str], root: Path = ROOT) -> dict[str, tuple[int, list[int]]]:
    """Each module's number of statements and its lines not run, from a coverage data file."""
    import coverage

    cov = coverage.Coverage(data_file=str(data_file))
    cov.load()
    counts = {}
    for module in modules:
        _, statements, _, missing, _ = cov.analysis2(str(root / module))
        counts[module] = (len(statements), list(missing))
    return counts


def percent(run: int, statements: int) -> float:
    """Lines run as a percentage [%]; a module without statements counts as fully run."""
    return 100.0 * run / statements if statements else 100.0


def failures(counts: dict[str, tuple[int, list[int]]]) -> tuple[list[str], float]:
    """The gated modules under :data:`MODULE_MINIMUM` and the total over all of them [%]."""
    low = [m for m, (n, missing) in counts.items() if percent(n - len(missing), n) < MODULE_MINIMUM]
    statements = sum(n for n, _ in counts.values())
    run = statements - sum(len(missing) for _, missing in counts.values())
    return low, percent(run, statements)


def _line_ranges(lines: list[int]) -> str:
    """``[1, 2, 3, 7]`` as ``"1-3, 7"``."""
    ranges: list[list[int]] = []
    for line in sorted(lines):
        if ranges and line == ranges[-1][1] + 1:
            ranges[-1][1] = line
        else:
            ranges.append([line, line])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in ranges)


def main(argv: list[str]) -> int:
    show_all = "--all" in argv
    files = [a for a in argv if a != "--all"]
    data_file = Path(files[0]) if files else Path(".coverage")
    if not data_file.is_file():
        print(f"coverage gate: no coverage data at {data_file} (run pytest --cov=tetherdrag_cli first)")
        return 1
    counts = line_counts(data_file, gated_modules())
    low, total = failures(counts)
    for module, (n, missing) in counts.items():
        figure = percent(n - len(missing), n)
        if show_all or module in low:
            print(f"{figure:6.1f} %  {n:5d} lines  {module}")
        if module in low:
            print(f"          not run: {_line_ranges(missing)}")
    for module, reason in EXCLUDED.items():
        if show_all:
            print(f"     -    excluded  {module}: {reason}")
    passed = not low and total >= TOTAL_MINIMUM
    verdict = "passed" if passed else "FAILED"
    print(
        f"coverage gate {verdict}: {len(counts)} modules of {', '.join(g for g in GATED if (ROOT / g).is_dir())}; "
        f"{len(low)} under {MODULE_MINIMUM:.0f} %; total {total:.2f} % (at least {TOTAL_MINIMUM:.0f} %)"
    )
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
