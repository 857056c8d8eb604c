"""Quadrature rules on the segment: the nodes ``phi_i`` and weights ``w_i`` of a drag model.

Every element model is a quadrature rule on the drag density ``f(phi)``: the total drag
``D = sum_i w_i f(phi_i)`` and its first moment ``M1 = sum_i w_i phi_i f(phi_i)`` [N], from which
the moment and every split rule follow (:mod:`tetherdrag_cli.physics.split`). The note's 'multi'
with ``N_E`` elements is the midpoint rule, ``phi_e = (e + 1/2) / N_E``, ``w_e = 1 / N_E``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class QuadratureRule:
    """Nodes and weights of a rule on ``phi in [0, 1]``.

    Parameters
    ----------
    name : str
        The rule's name (a key of ``QUADRATURES``).
    n_elements : int
        The ``N`` the rule was built for (``elements`` of a case).
    nodes : ndarray, shape (K,)
        ``phi_i`` in [0, 1] [-], increasing.
    weights : ndarray, shape (K,)
        ``w_i`` [-], summing to 1.

    Examples
    --------
    >>> rule = midpoint_rule(4)
    >>> rule.nodes.tolist(), rule.weights.tolist(), rule.evaluations
    ([0.125, 0.375, 0.625, 0.875], [0.25, 0.25, 0.25, 0.25], 4)
    """

    name: str
    n_elements: int
    nodes: NDArray[np.float64]
    weights: NDArray[np.float64]

    @property
    def evaluations(self) -> int:
        """Drag evaluations per segment (``K``, the number of nodes)."""
        return int(self.nodes.shape[0])


def midpoint_rule(n_elements: int) -> QuadratureRule:
    """The note's 'multi': ``N_E`` equal elements, each evaluated at its midpoint (eqs. 1-10)."""
    if n_elements < 1:
        raise ValueError(f"the midpoint rule needs N_E >= 1, got {n_elements}")
    nodes = (np.arange(n_elements) + 0.5) / n_elements
    return QuadratureRule("midpoint", n_elements, nodes, np.full(n_elements, 1.0 / n_elements))


#: Quadrature rules by their case-file name (``[models] quadrature``): ``N -> QuadratureRule``.
QUADRATURES: dict[str, Callable[[int], QuadratureRule]] = {"midpoint": midpoint_rule}
