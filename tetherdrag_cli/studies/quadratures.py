"""Which quadrature rule, at what cost: the convergence study of every rule, compared by drag evaluations.

For an optimiser the cost of a tether model is the number of drag evaluations per segment (one
per node of the rule: ``N`` for the midpoint, Gauss and graded rules, ``N + 1`` for the
trapezoid), since the nodes and weights are constants of the NLP. :func:`compare_quadratures`
runs :func:`~tetherdrag_cli.studies.convergence.convergence_study` once per rule and names, for
each tolerance, the rule that meets it with the fewest evaluations (``cheapest``), beside what
the note's midpoint rule needs. Only answers reached in the sweep count for ``cheapest``: a power
law fitted to a rule that converges faster than any power (Gauss on a smooth integrand) would
extrapolate nonsense. The midpoint's own answer may be extrapolated (its order is fitted and
stable), and says so.

:func:`orbit_quadratures` answers the same for a whole orbit: the fixed rule and ``N`` whose
worst instant meets each tolerance with the fewest evaluations.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..physics.environment import Environment
from ..physics.fast import model_forces
from ..physics.models import QUANTITIES, NodeForces, normalised_errors
from ..physics.quadrature import DEFAULT_QUADRATURE, QUADRATURES, evaluations, quadrature_rule
from ..physics.reference import DEFAULT_RTOL
from ..physics.segment import SegmentStates
from ..physics.split import DEFAULT_RULE
from .convergence import DEFAULT_TOLERANCES, Convergence, ElementsNeeded, convergence_study
from .sweep import worst_defined

#: The sweep of a comparison when none is given: every N up to 16 (the rules that converge fast
#: are decided there), then roughly doubling to 1024 (the midpoint's tail).
COMPARISON_ELEMENTS = (*range(1, 17), 24, 32, 48, 64, 96, 128, 256, 512, 1024)


@dataclass(frozen=True)
class Cheapest:
    """The rule meeting a tolerance with the fewest drag evaluations per segment.

    ``quadrature`` is ``None`` when no rule reached the tolerance in the sweep.
    """

    tolerance: float
    quadrature: str | None
    n_elements: int | None
    evaluations: int | None


@dataclass(frozen=True)
class QuadratureComparison:
    """The convergence study of every rule, and the cheapest rule per tolerance.

    Parameters
    ----------
    studies : dict of str to Convergence
        One study per rule, by name, in the order asked.
    cheapest : tuple of Cheapest
        One per tolerance, in the order given.
    """

    studies: dict[str, Convergence]
    cheapest: tuple[Cheapest, ...]

    def evaluations(self, quadrature: str) -> NDArray[np.int64]:
        """Drag evaluations per segment of each row of ``quadrature``'s sweep."""
        n = self.studies[quadrature].sweep.n_elements
        return np.array([evaluations(quadrature, int(k)) for k in n], dtype=np.int64)

    def evaluations_for(self, quadrature: str, n: int) -> int:
        """Drag evaluations per segment of ``quadrature`` built for ``N = n``."""
        return evaluations(quadrature, n)

    def worst_error(self, quadrature: str) -> NDArray[np.float64]:
        """The largest normalised error of the four quantities, per row [-] (NaN if undefined)."""
        err = np.stack([self.studies[quadrature].sweep.error[q] for q in QUANTITIES])
        return np.where(np.isfinite(err).all(axis=0), err.max(axis=0), np.nan)

    def needed(self, quadrature: str, tolerance: float) -> ElementsNeeded:
        """What the study of ``quadrature`` says ``tolerance`` needs."""
        return next(e for e in self.studies[quadrature].needed if e.tolerance == tolerance)


def _cheapest(studies: dict[str, Convergence], tolerance: float) -> Cheapest:
    best: tuple[int, int, str] | None = None
    for name, study in studies.items():
        answer = next(e for e in study.needed if e.tolerance == tolerance)
        if answer.n_elements is None or answer.extrapolated:
            continue
        cost = evaluations(name, answer.n_elements)
        if best is None or cost < best[0]:
            best = (cost, answer.n_elements, name)
    if best is None:
        return Cheapest(tolerance, None, None, None)
    return Cheapest(tolerance, best[2], best[1], best[0])


def compare_quadratures(
    states: SegmentStates,
    environment: Environment,
    quadratures: Sequence[str] | None = None,
    n_elements: Sequence[int] = COMPARISON_ELEMENTS,
    epsilon: float = 1e-6,
    rule: str = DEFAULT_RULE,
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
    rtol: float = DEFAULT_RTOL,
    progress: Callable[[int, int], None] | None = None,
) -> QuadratureComparison:
    """Sweep ``N`` of every rule in ``quadratures`` on one segment state and compare them.

    Parameters as :func:`~tetherdrag_cli.studies.convergence.convergence_study`, with
    ``quadratures`` the rules (keys of ``QUADRATURES``; default all, registered ones included);
    ``progress`` is called as ``progress(done, total)`` over all rules' sweeps.

    Examples
    --------
    The note's worked example (``64 phi^2``): Gauss-Legendre with 2 nodes is exact; the
    midpoint rule's error of the total is ``1/(4 N^2)``, 1e-2 at ``N = 5``:

    >>> from tetherdrag_cli.io.case import load_case
    >>> case = load_case("cases/note-worked-example.toml")
    >>> c = compare_quadratures(case.states, case.environment, ("midpoint", "gauss"), range(1, 9),
    ...                         epsilon=case.epsilon, tolerances=[1e-2])
    >>> c.cheapest[0].quadrature, c.cheapest[0].n_elements, c.cheapest[0].evaluations
    ('gauss', 2, 2)
    >>> round(float(c.studies["midpoint"].sweep.error["total"][4]), 12)
    0.01
    """
    quadratures = tuple(QUADRATURES) if quadratures is None else tuple(quadratures)
    for name in quadratures:
        QUADRATURES.known(name)
    ns = sorted({1, *(int(n) for n in n_elements)})
    total = len(ns) * len(quadratures)
    studies: dict[str, Convergence] = {}
    for k, name in enumerate(quadratures):
        step = None
        if progress is not None:
            done = k * len(ns)

            def step(i: int, _count: int, done: int = done) -> None:
                progress(done + i, total)

        studies[name] = convergence_study(
            states, environment, ns, epsilon, rule, tolerances, rtol, progress=step, quadrature=name
        )
    tols = [float(t) for t in tolerances]
    return QuadratureComparison(studies, tuple(_cheapest(studies, t) for t in tols))


@dataclass(frozen=True)
class OrbitQuadratures:
    """The worst instant of an orbit for every rule and ``N``, and the cheapest per tolerance.

    Parameters
    ----------
    n_elements : tuple of int
        The ``N`` swept.
    worst : dict of str to dict of str to ndarray
        ``worst[rule][quantity][k]``: the largest normalised error over the orbit at
        ``n_elements[k]`` [-], for the quantities upper, lower and total.
    cheapest : tuple of Cheapest
        Per tolerance, the fixed rule and ``N`` meeting it at every instant (all three
        quantities) with the fewest evaluations; ``None`` when none in the sweep does.
    """

    n_elements: tuple[int, ...]
    worst: dict[str, dict[str, NDArray[np.float64]]]
    cheapest: tuple[Cheapest, ...]

    def reached(self, quadrature: str, tolerance: float) -> int | None:
        """The smallest ``N`` of the sweep at which ``quadrature`` meets ``tolerance`` everywhere."""
        worst = self.worst[quadrature]
        ok = np.logical_and.reduce([worst[q] <= tolerance for q in ORBIT_QUANTITIES])
        return self.n_elements[int(np.argmax(ok))] if ok.any() else None


ORBIT_QUANTITIES = ("upper", "lower", "total")


def orbit_quadratures(
    states: SegmentStates,
    environment: Environment,
    reference: NodeForces,
    epsilon: float,
    rule: str,
    quadratures: Sequence[str],
    n_elements: Sequence[int] = COMPARISON_ELEMENTS,
    tolerances: Sequence[float] = DEFAULT_TOLERANCES,
) -> OrbitQuadratures:
    """Which fixed rule is the cheapest for every instant of an orbit (``M`` states of one segment).

    Parameters
    ----------
    states : SegmentStates
        The segment at every instant.
    environment : Environment
        Wind, air, drag coefficient and law.
    reference : NodeForces
        The reference at every instant, through ``rule``.
    epsilon : float
        Smooth-norm parameter [m/s, m].
    rule : str
        Split rule.
    quadratures : sequence of str
        The rules to compare.
    n_elements : sequence of int
        The ``N`` to sweep.
    tolerances : sequence of float
        Tolerances on the worst instant's error [-].
    """
    ns = tuple(sorted({int(n) for n in n_elements}))
    worst: dict[str, dict[str, NDArray[np.float64]]] = {}
    for name in quadratures:
        rows: dict[str, list[float]] = {q: [] for q in ORBIT_QUANTITIES}
        for n in ns:
            quad = quadrature_rule(name, n, states, environment)
            forces = model_forces(states, environment, n, epsilon, rule, ["multi"], quad)["multi"]
            err = normalised_errors(forces, reference, states.length)
            for q in ORBIT_QUANTITIES:
                rows[q].append(worst_defined(err[q]))
        worst[name] = {q: np.array(v) for q, v in rows.items()}
    cheapest = []
    for tol in tolerances:
        best: tuple[int, int, str] | None = None
        for name in quadratures:
            ok = np.logical_and.reduce([worst[name][q] <= tol for q in ORBIT_QUANTITIES])
            if ok.any():
                n = ns[int(np.argmax(ok))]  # as OrbitQuadratures.reached
                cost = evaluations(name, n)
                if best is None or cost < best[0]:
                    best = (cost, n, name)
        cheapest.append(
            Cheapest(float(tol), None, None, None)
            if best is None
            else Cheapest(float(tol), best[2], best[1], best[0])
        )
    return OrbitQuadratures(ns, worst, tuple(cheapest))


__all__ = [
    "COMPARISON_ELEMENTS",
    "DEFAULT_QUADRATURE",
    "Cheapest",
    "OrbitQuadratures",
    "QuadratureComparison",
    "compare_quadratures",
    "orbit_quadratures",
]
