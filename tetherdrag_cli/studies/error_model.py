"""The error model behind an ``N_E`` beyond the sweep: which terms, fitted over which points.

:func:`fit_error_model` chooses, from the order predicted from the case
(:mod:`~tetherdrag_cli.studies.asymptotics`) and the data, the model of one quantity's error
(:class:`ErrorModel`: two-term, power, envelope or local-slope), fits it over several windows of
the finest points above the floor, and attaches a :class:`ModelSolver` that gives the ``N_E`` of a
tolerance and its range over the windows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .asymptotics import PredictedOrder


@dataclass(frozen=True)
class ErrorModel:
    """The model of one quantity's error behind an extrapolated ``N_E``.

    Parameters
    ----------
    quantity : str
        'total', 'upper', 'lower' or 'moment'.
    kind : str
        'two-term' (``|C1 N^-2 + C2 N^-p|``, vector coefficients, a singular term predicted),
        'power' (``|C N^-p|`` with the predicted ``p``, a smooth density), 'envelope'
        (``C N^-p`` through the largest ``e N^p`` of the fit points: an oscillating error),
        'local-slope' (``e_K (N / N_K)^-s`` with the finest local slope ``s``: the predicted
        order is not reached yet, or holds only up to logarithms) or 'none'.
    exponents : tuple of float
        The powers of ``N^-1`` in the model [-].
    fit_range : tuple of int or None
        First and last ``N_E`` of the points fitted.
    note : str
        What the fit did, in words.
    """

    quantity: str
    kind: str
    exponents: tuple[float, ...]
    fit_range: tuple[int, int] | None
    note: str


class ModelSolver:
    """An error model's coefficients, fitted over several windows; ``solve(tol)`` gives N_E."""

    def __init__(
        self,
        model: ErrorModel,
        candidates: list[Callable[[float], float]],
        best: int,
        bias: Callable[[float], float] | None = None,
    ) -> None:
        self.model = model
        self.candidates = candidates
        self.best = best
        self.bias = bias

    def solve(self, tol: float, start: int) -> tuple[int | None, tuple[int, int] | None]:
        """The best window's N_E and the range over every window (None where it never gets there)."""
        if not self.candidates:
            return None, None
        answers = [_smallest_n(e, tol, start) for e in self.candidates]
        best = answers[self.best] if self.best < len(answers) else None
        if self.bias is not None:
            # The smoothing bias grows like N^2 and adds to (or takes from) the discretisation
            # error: both ends of its effect on the best model widen the range.
            e, b = self.candidates[self.best], self.bias
            answers.append(_smallest_n(lambda x: e(x) + b(x), tol, start))
            answers.append(_smallest_n(lambda x: max(e(x) - b(x), 0.0), tol, start))
        found = [a for a in answers if a is not None]
        if best is None and found:
            best = max(found)
        return best, ((min(found), max(found)) if found else None)


def _smallest_n(err: Callable[[float], float], tol: float, start: int, limit: float = 1e12) -> int | None:
    """Smallest integer N > start with ``err(N) <= tol``, assuming one crossing (geometric scan +
    integer bisection)."""
    lo = start
    hi = max(start + 1, 1)
    while err(hi) > tol:
        lo = hi
        hi *= 2
        if hi > limit:
            return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if err(mid) <= tol:
            hi = mid
        else:
            lo = mid
    return int(hi)


def fit_error_model(
    n: NDArray[np.int64],
    deviation: NDArray[np.float64],
    clean: NDArray[np.bool_],
    predicted: PredictedOrder,
    quantity: str,
    oscillating: bool,
    bias: NDArray[np.float64] | None = None,
) -> ErrorModel:
    """The error model of one quantity, chosen from the predicted order and the data.

    Parameters
    ----------
    n : ndarray of int, shape (K,)
        ``N_E`` of the sweep.
    deviation : ndarray, shape (K, 3)
        Signed normalised errors (``Sweep.deviation[quantity]``).
    clean : ndarray of bool, shape (K,)
        Points above the floor.
    predicted : PredictedOrder
        The prediction from the case.
    quantity : str
        Which quantity.
    oscillating : bool
        Whether the observed error oscillates
        (:func:`~tetherdrag_cli.studies.fits.oscillation_count` >= 2).
    bias : ndarray, shape (K,), optional
        The smoothing bias at the sweep points (``Sweep.smoothing_bias[quantity]``); its growth
        ``~ N^2`` from the finest point widens the range of an answer beyond the sweep.

    Returns
    -------
    ErrorModel
        With ``_solver`` attached for
        :func:`~tetherdrag_cli.studies.elements_needed.find_elements_needed` (not part of the public
        fields).
    """
    model, solver = _fit_model(n, deviation, clean, predicted, quantity, oscillating)
    if bias is not None and len(bias) and bias[-1] > 0.0 and solver.candidates:
        b_last, n_last = float(bias[-1]), float(n[-1])
        solver.bias = lambda x: b_last * (x / n_last) ** 2
    object.__setattr__(model, "_solver", solver)
    return model


def _fit_model(
    n: NDArray[np.int64],
    deviation: NDArray[np.float64],
    clean: NDArray[np.bool_],
    predicted: PredictedOrder,
    quantity: str,
    oscillating: bool,
) -> tuple[ErrorModel, ModelSolver]:
    norm = np.linalg.norm(deviation, axis=-1) if deviation.size else np.zeros(len(n))
    idx = np.flatnonzero(clean & np.isfinite(norm) & (norm > 0.0))
    none = ErrorModel(quantity, "none", (), None, "fewer than 2 points above the floor: no error model")
    if idx.size < 2:
        return none, ModelSolver(none, [], 0)
    nf = n.astype(float)
    p = float(predicted.value[quantity])
    last = int(idx[-1])

    if oscillating or (predicted.oscillating and _jumps(norm[idx])):
        # Envelope of N^p e over the finer half of the clean points (at least 3).
        part = idx[-max(3, idx.size // 2) :]
        c = norm[part] * nf[part] ** p
        hi, lo = float(c.max()), float(c.min())
        rng = (int(n[part[0]]), int(n[part[-1]]))
        m = ErrorModel(
            quantity,
            "envelope",
            (p,),
            rng,
            f"the error oscillates: C N^-{p:g} with C the largest N^{p:g} e over N_E {rng[0]}..{rng[1]} "
            f"(the smallest gives the other end of the range); C = {hi:.3g}..{lo:.3g}",
        )
        return m, ModelSolver(m, [_power_law(hi, p), _power_law(lo, p)], 0)

    if predicted.preasymptotic and (predicted.asymptotic_from or 0.0) * 10.0 > nf[last]:
        # The predicted order holds only up to logarithms or beyond the sweep: the finest local
        # slope (conservative while the slope climbs) and the predicted order bound the answer.
        pairs = [(a, b) for a, b in zip(idx[:-1], idx[1:], strict=True) if b == a + 1]
        local = [-math.log(norm[b] / norm[a]) / math.log(nf[b] / nf[a]) for a, b in pairs[-2:]]
        s = local[-1] if local else p
        e_last, n_last = float(norm[last]), float(nf[last])
        # The best: the finest slope; the range: the slope before it and the predicted order.
        slopes = [s, *sorted({*local[:-1], max(p, s)} - {s})] if s > 0 else [p]
        m = ErrorModel(
            quantity,
            "local-slope",
            tuple(slopes),
            (int(n[last]) if not pairs else int(n[pairs[-1][0]]), int(n[last])),
            f"e_K (N / N_K)^-s from the finest point, s = the finest local slope {s:.3g} (the predicted "
            f"order {p:g} holds only for N_E >> {predicted.asymptotic_from or 0.0:.3g}); the predicted "
            "order gives the other end of the range",
        )
        cands: list[Callable[[float], float]] = [_power_law(e_last * n_last**k, k) for k in slopes if k > 0]
        return m, ModelSolver(m, cands, 0)

    # The singular terms of the expansion (at most three: more would need more points than a
    # sweep has above the floor).
    singular_terms = tuple(t for t in predicted.terms if t >= p - 1e-9)[:3] or (p,)
    exps: tuple[float, ...] = (2.0, *singular_terms) if p < 2.0 - 1e-9 else (p,)
    kind = "two-term" if len(exps) == 2 else ("power" if len(exps) == 1 else f"{len(exps)}-term")
    k_min = len(exps) + (1 if len(exps) >= 2 else 0)
    if idx.size < k_min:
        exps, kind, k_min = (p,), "power", 1
    # Windows: the finest k clean points, k = k_min .. k_min + 3; the best is k_min + 1 (or the
    # largest available), the others give the range.
    windows = [idx[-k:] for k in range(k_min, min(idx.size, k_min + 3) + 1)]

    def fitted(w: NDArray[np.int64], powers: tuple[float, ...]) -> Callable[[float], float]:
        basis = np.stack([nf[w] ** -x for x in powers], axis=1)  # (k, m)
        weight = 1.0 / norm[w]
        coef, *_ = np.linalg.lstsq(basis * weight[:, None], deviation[w] * weight[:, None], rcond=None)

        def err(x: float) -> float:
            return float(np.linalg.norm(sum(coef[j] * x ** -powers[j] for j in range(len(powers)))))

        return err

    cands = [fitted(w, exps) for w in windows]
    # The range also holds the model with the next term of the expansion, N^-(p+1), where
    # enough points allow it: how much the neglected terms could move the answer.
    if len(exps) >= 2:
        cands += [fitted(idx[-k:], (*exps, p + 1.0)) for k in (k_min + 2, k_min + 3) if idx.size >= k]
    best = min(1, len(windows) - 1)
    w = windows[best]
    terms = " + ".join(f"C{j + 1} N^-{x:.3g}" for j, x in enumerate(exps))
    m = ErrorModel(
        quantity,
        kind,
        exps,
        (int(n[w[0]]), int(n[w[-1]])),
        f"|{terms}| (vector coefficients, weighted least squares) over the finest {len(w)} points above "
        f"the floor, N_E {int(n[w[0]])}..{int(n[w[-1]])}; range: the same model over the finest "
        f"{len(windows[0])} to {len(windows[-1])} points"
        + (", and with a third term N^-(p+1)" if len(cands) > len(windows) else ""),
    )
    return m, ModelSolver(m, cands, best)


def _power_law(c: float, p: float) -> Callable[[float], float]:
    """``N -> c N^-p``."""

    def err(x: float) -> float:
        return float(c * x**-p)

    return err


def _jumps(e: NDArray[np.float64]) -> bool:
    """Whether consecutive errors of an expected-oscillating case do not fall monotonically."""
    return bool(np.any(np.diff(e) >= 0.0))


__all__ = ["ErrorModel", "ModelSolver", "fit_error_model"]
