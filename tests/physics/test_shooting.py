"""The multiple shooting behind the flexible tether (physics/shooting.py): its linear algebra
and its batches, against numpy's own solve and against the same shapes solved one at a time."""

from __future__ import annotations

import numpy as np
from conftest import CASES

import tetherdrag_cli as td
from tetherdrag_cli.physics import shooting
from tetherdrag_cli.physics.flexible import solve_shapes


def test_one_singular_system_leaves_the_others_solved() -> None:
    """numpy's batched solve fails for the whole batch when one matrix is singular: the others
    are then solved one by one (each against numpy's solve of that matrix alone), the singular
    one is NaN."""
    rng = np.random.default_rng(3)
    matrix = rng.normal(size=(4, 4, 4))
    matrix[2] = 0.0  # singular
    rhs = rng.normal(size=(4, 4))
    solution = shooting._solve_each(matrix, rhs)
    assert np.isnan(solution[2]).all()
    for i in (0, 1, 3):
        np.testing.assert_allclose(solution[i], np.linalg.solve(matrix[i], rhs[i]), rtol=1e-12)


def test_a_large_batch_keeps_its_jacobian_and_finds_the_same_shapes() -> None:
    """Above FRESH_POINTS (states x panels x 8 per evaluation) Newton keeps its Jacobian between
    iterations (a chord method); the shapes are those solved one at a time with a fresh Jacobian
    at every iteration, to far below the tolerance (1e-8 of |D_ref|)."""
    case = td.load_case(CASES / "flexible-main-tether.toml")
    tensions = np.geomspace(1500.0, 9000.0, 30)
    panels = shooting.panel_edges().size - 1
    assert tensions.size * panels * 8 > shooting.FRESH_POINTS  # the batch takes the chord method
    states = case.states.take(np.zeros(tensions.size, dtype=int))
    batch = solve_shapes(states, case.environment, case.tether, case.epsilon, tension=tensions)
    assert batch.converged.all()
    for i in (0, 17, 29):
        alone = td.flexible_shape(case, tension=float(tensions[i]))
        scale = float(alone.drag_scale[0])
        assert np.linalg.norm(batch.upper[i] - alone.upper[0]) < 1e-9 * scale
        assert np.linalg.norm(batch.lower[i] - alone.lower[0]) < 1e-9 * scale
        assert abs(batch.length[i] - alone.length[0]) < 1e-9 * float(alone.length[0])
