"""The checks of ``studies.batch`` that the command line answers before they are reached:
``BatchOptions`` refusing what it cannot compute, ``write_example`` refusing no states and
stopping when asked, ``run_batch`` refusing to overwrite its own state file.

Expected values: the documented contract of each (``BatchOptions``'s parameters: ``N_E >= 1``, a
split rule of ``SPLIT_RULES``, a rule of ``QUADRATURES``, a non-empty subset of
``MODEL_NAMES`` without repeats, ``chunk_size`` and ``workers`` >= 1; ``BatchInterrupted``:
"nothing was written"; an output is never an input, docs/outputs.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import CASES, random_states
from input_files import write_states

from tetherdrag_cli.errors import InputError
from tetherdrag_cli.io.case import load_case
from tetherdrag_cli.studies.batch import BatchInterrupted, BatchOptions, run_batch, write_example


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"n_elements": 0}, r"n_elements must be >= 1, got 0"),
        ({"rule": "magic"}, r"unknown split rule 'magic'"),
        ({"quadrature": "simpson"}, r"unknown quadrature rule 'simpson'"),
        ({"models": ()}, r"models must be a non-empty subset of"),
        ({"models": ("multi", "double")}, r"models must be a non-empty subset of"),
        ({"models": ("multi", "multi")}, r"models repeated: \('multi', 'multi'\)"),
        ({"chunk_size": 0}, r"chunk_size and workers must be >= 1"),
        ({"workers": 0}, r"chunk_size and workers must be >= 1"),
    ],
)
def test_options_refuse_what_cannot_be_computed(override: dict[str, object], message: str) -> None:
    arguments: dict[str, object] = {"n_elements": 4, "rule": "equivalent", "epsilon": 1e-6, **override}
    with pytest.raises(ValueError, match=message):
        BatchOptions(**arguments)  # type: ignore[arg-type]


def test_an_example_of_no_states_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"n_states must be >= 1, got 0"):
        write_example(tmp_path / "s.h5", 0)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("stop_at", [1, 4])
def test_an_example_stopped_writes_nothing(tmp_path: Path, stop_at: int) -> None:
    # 30 states in chunks of 10: stop() is asked before each of the 3 chunks and once before the
    # rename. Stopped at the first question or at the last: no state file, no temporary file.
    calls: list[None] = []

    def stop() -> bool:
        calls.append(None)
        return len(calls) == stop_at

    with pytest.raises(BatchInterrupted):
        write_example(tmp_path / "s.h5", 30, chunk_size=10, stop=stop)
    assert len(calls) == stop_at and list(tmp_path.iterdir()) == []


def test_the_results_never_overwrite_the_states(tmp_path: Path, rng) -> None:
    states = write_states(tmp_path / "s.h5", random_states(rng, 4))
    case = load_case(CASES / "crosswind-main-tether.toml", require_segment=False)
    options = BatchOptions(n_elements=4, rule="equivalent", epsilon=1e-6)
    with pytest.raises(InputError, match=r"the output file would overwrite the state file"):
        run_batch(states, case, states, options)
    assert [p.name for p in tmp_path.iterdir()] == ["s.h5"]
