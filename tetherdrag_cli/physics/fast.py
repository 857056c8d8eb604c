"""The fast path: the note's three models fused into one compiled loop over states and elements.

For each state the loop computes the drag of ``N_E`` elements (eqs. 1-10) and of the one
element of 'split' and 'single', sums them into the total drag ``D`` and its first moment
``M1`` (:mod:`tetherdrag_cli.physics.elements`), and turns them into the moment about the midpoint
``tau = t x (M1 - D/2)`` and the node forces of the split rule, without a temporary array of
shape (M, N_E, 3). It is the same arithmetic, in the same order, as
:func:`~tetherdrag_cli.physics.elements.element_load` followed by :func:`~tetherdrag_cli.physics.models.node_forces`;
the tests hold the two to round-off (``tests/test_fast.py``).

It covers the environments of the core: uniform, power-law and log wind, uniform air and a
constant drag coefficient with the note's drag law. :func:`kernel_parameters` returns ``None``
for anything else (an air model varying with height, a Reynolds-number drag coefficient, another
drag law), and :func:`model_forces` then evaluates the generic numpy path,
:func:`~tetherdrag_cli.physics.models.evaluate_states`, which supports every option. It does the same
when numba is not installed, or when the environment variable ``TETHERDRAG_NO_NUMBA`` is set to
a value other than ``""`` or ``"0"``.

The compiled loop is numba's, built on first use with ``cache=True``: the machine code is
written beside this module (or, where that is read-only, to numba's user cache) and loaded from
there by later processes. Split rules other than ``equivalent``, ``lever`` and ``half`` (the
note's printed ``document`` rule) are applied afterwards to ``D`` and ``M1`` by
:data:`~tetherdrag_cli.physics.split.SPLIT_RULES` itself.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .drag_coefficient import ConstantDragCoefficient
from .elements import SegmentLoad
from .environment import Environment, LogWind, PowerWind, UniformAir, UniformWind
from .models import MODEL_NAMES, NodeForces, evaluate_states
from .quadrature import QuadratureRule
from .segment import SegmentStates
from .split import DEFAULT_RULE, SPLIT_RULES

#: Wind profiles of the compiled loop, by the code it uses for them.
WIND_CODES: dict[type, int] = {UniformWind: 0, PowerWind: 1, LogWind: 2}
#: Split rules the compiled loop applies itself, by code; others go through ``SPLIT_RULES``.
FUSED_RULES = {"equivalent": 0, "lever": 1, "half": 2}
#: Fields of :class:`Environment` the compiled loop knows; any other means "not supported".
KNOWN_ENVIRONMENT_FIELDS = frozenset({"wind", "air", "drag_coefficient", "law"})
#: The drag law the compiled loop implements: the note's eq. (10), by the class and ``name``
#: of ``Environment.law`` (an environment without a ``law`` uses it too).
NOTE_LAW = ("NoteLaw", "note")
#: Element evaluations per call of the numpy path (keeps its (M, N_E, 3) temporaries in cache).
NUMPY_ELEMENT_BUDGET = 100_000
#: Environment variable that disables numba.
NO_NUMBA_VARIABLE = "TETHERDRAG_NO_NUMBA"

_MODEL_INDEX = {name: i for i, name in enumerate(MODEL_NAMES)}
_QUANTITY_INDEX = {"total": 0, "moment": 1, "upper": 2, "lower": 3}


@dataclass(frozen=True)
class KernelParameters:
    """The environment as the numbers the compiled loop reads.

    Parameters
    ----------
    wind_code : int
        0 uniform, 1 power law, 2 log law (:data:`WIND_CODES`).
    wind : ndarray, shape (4,)
        ``[u_ref, z_ref, alpha or z0, ln(z_ref / z0)]`` [m/s, m, - or m, -]; unused entries 0.
    direction : ndarray, shape (3,)
        Unit wind direction [-], normalised as the wind models do.
    density : float
        Air density [kg/m^3].
    cd : float
        Drag coefficient [-].
    """

    wind_code: int
    wind: NDArray[np.float64]
    direction: NDArray[np.float64]
    density: float
    cd: float


def kernel_parameters(environment: Environment) -> KernelParameters | None:
    """The compiled loop's parameters of ``environment``, or ``None`` if it is not covered.

    Covered: exactly the classes :class:`UniformWind`, :class:`PowerWind`, :class:`LogWind`,
    :class:`UniformAir` and :class:`ConstantDragCoefficient` (not subclasses, which may behave
    differently), no environment fields beyond wind, air, drag coefficient and drag law, and
    the law, if the environment has one, the note's (class ``NoteLaw``, name ``"note"``).
    """
    fields = getattr(type(environment), "__dataclass_fields__", None)
    if fields is None or set(fields) - KNOWN_ENVIRONMENT_FIELDS:
        return None
    law = getattr(environment, "law", None)
    if law is not None and (type(law).__name__, getattr(law, "name", None)) != NOTE_LAW:
        return None
    wind: Any = environment.wind
    air, drag = environment.air, environment.drag_coefficient
    code = WIND_CODES.get(type(wind))
    if code is None or type(air) is not UniformAir or type(drag) is not ConstantDragCoefficient:
        return None
    if drag.needs_reynolds:
        return None
    params = np.zeros(4)
    params[0] = float(wind.speed)
    if isinstance(wind, PowerWind):
        params[1], params[2] = float(wind.reference_height), float(wind.exponent)
    elif isinstance(wind, LogWind):
        params[1], params[2] = float(wind.reference_height), float(wind.roughness)
        # The same expression, on the same numbers, as LogWind.speed_at.
        params[3] = np.log(wind.reference_height / wind.roughness)
    d = np.asarray(wind.direction, dtype=np.float64).reshape(3)
    direction = d / np.linalg.norm(d)  # as environment._unit_direction
    return KernelParameters(code, params, direction, float(air.density_value), float(drag.cd))


def state_rows(states: SegmentStates, start: int, stop: int) -> SegmentStates:
    """States ``start:stop`` as views (no copy)."""
    return SegmentStates(
        states.upper_position[start:stop],
        states.lower_position[start:stop],
        states.upper_velocity[start:stop],
        states.lower_velocity[start:stop],
        states.diameter[start:stop],
    )


def numba_enabled() -> bool:
    """Whether the environment variable allows numba (it is read on every call)."""
    return os.environ.get(NO_NUMBA_VARIABLE, "") in ("", "0")


def _fused_loop(
    qu: Any,
    ql: Any,
    vu: Any,
    vl: Any,
    diameter: Any,
    wind_code: int,
    wind: Any,
    direction: Any,
    density: float,
    cd: float,
    n_elements: int,
    epsilon: float,
    rule_code: int,
    want: Any,
    out: Any,
    first: Any,
) -> None:  # pragma: no cover - compiled by numba; tested through model_forces
    """Loop body compiled by numba; see :func:`fused_model_forces` for the arguments."""
    m = qu.shape[0]
    eps2 = epsilon * epsilon
    smooth_one = epsilon * epsilon  # (1 * eps)^2: length smoothing of one element
    smooth_n = (n_elements * epsilon) * (n_elements * epsilon)
    u_ref = wind[0]
    z_ref = wind[1]
    shape = wind[2]
    log_ref = wind[3]
    w0 = direction[0]
    w1 = direction[1]
    w2 = direction[2]
    half_density = 0.5 * density
    phis = np.empty(n_elements)  # (e + 1/2) / N_E, as elements.element_midpoints
    for e in range(n_elements):
        phis[e] = (e + 0.5) / n_elements
    phi_one = 0.5
    for i in range(m):
        t0 = qu[i, 0] - ql[i, 0]
        t1 = qu[i, 1] - ql[i, 1]
        t2 = qu[i, 2] - ql[i, 2]
        dv0 = vu[i, 0] - vl[i, 0]
        dv1 = vu[i, 1] - vl[i, 1]
        dv2 = vu[i, 2] - vl[i, 2]
        length_sq = t0 * t0 + t1 * t1 + t2 * t2
        for model in range(2):  # 0: the one element of 'split'/'single'; 1: the N_E of 'multi'
            if model == 0 and want[0] == 0 and want[1] == 0:
                continue
            if model == 1 and want[2] == 0:
                continue
            n = 1 if model == 0 else n_elements
            smooth = smooth_one if model == 0 else smooth_n
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            p0 = 0.0
            p1 = 0.0
            p2 = 0.0
            for e in range(n):
                phi = phi_one if model == 0 else phis[e]
                z = ql[i, 2] + phi * t2
                if wind_code == 0:
                    u = u_ref
                elif wind_code == 1:
                    if z > 0.0:
                        u = u_ref * (z / z_ref) ** shape
                    else:
                        u = 0.0
                else:
                    zc = z if z > shape else shape
                    u = u_ref * np.log(zc / shape) / log_ref
                a0 = u * w0 - (vl[i, 0] + phi * dv0)
                a1 = u * w1 - (vl[i, 1] + phi * dv1)
                a2 = u * w2 - (vl[i, 2] + phi * dv2)
                speed = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2 + eps2)
                speed_sq = speed * speed
                c0 = a1 * t2 - a2 * t1
                c1 = a2 * t0 - a0 * t2
                c2 = a0 * t1 - a1 * t0
                numerator = c0 * c0 + c1 * c1 + c2 * c2 + length_sq * eps2
                if speed_sq > 0.0:
                    perp_sq = numerator / speed_sq
                else:
                    perp_sq = length_sq
                l_perp = np.sqrt(perp_sq + smooth)
                scale = cd * (half_density * diameter[i]) * speed * l_perp
                f0 = scale * a0 / n
                f1 = scale * a1 / n
                f2 = scale * a2 / n
                s0 += f0
                s1 += f1
                s2 += f2
                p0 += phi * f0
                p1 += phi * f1
                p2 += phi * f2
            first[model, i, 0] = p0
            first[model, i, 1] = p1
            first[model, i, 2] = p2
            # tau = t x (M1 - D/2), the physical moment about the midpoint
            r0 = p0 - 0.5 * s0
            r1 = p1 - 0.5 * s1
            r2 = p2 - 0.5 * s2
            m0 = t1 * r2 - t2 * r1
            m1 = t2 * r0 - t0 * r2
            m2 = t0 * r1 - t1 * r0
            h0 = 0.5 * s0
            h1 = 0.5 * s1
            h2 = 0.5 * s2
            for target in range(3):
                if want[target] == 0 or (model == 0) != (target < 2):
                    continue
                out[target, 0, i, 0] = s0
                out[target, 0, i, 1] = s1
                out[target, 0, i, 2] = s2
                out[target, 1, i, 0] = m0
                out[target, 1, i, 1] = m1
                out[target, 1, i, 2] = m2
                code = 2 if target == 0 else rule_code
                if code == 0:  # equivalent: D/2 +- (tau x e)/L
                    length = np.sqrt(length_sq)
                    e0 = t0 / length
                    e1 = t1 / length
                    e2 = t2 / length
                    o0 = (m1 * e2 - m2 * e1) / length
                    o1 = (m2 * e0 - m0 * e2) / length
                    o2 = (m0 * e1 - m1 * e0) / length
                    out[target, 2, i, 0] = h0 + o0
                    out[target, 2, i, 1] = h1 + o1
                    out[target, 2, i, 2] = h2 + o2
                    out[target, 3, i, 0] = h0 - o0
                    out[target, 3, i, 1] = h1 - o1
                    out[target, 3, i, 2] = h2 - o2
                elif code == 1:  # lever: M1 and D - M1
                    out[target, 2, i, 0] = p0
                    out[target, 2, i, 1] = p1
                    out[target, 2, i, 2] = p2
                    out[target, 3, i, 0] = s0 - p0
                    out[target, 3, i, 1] = s1 - p1
                    out[target, 3, i, 2] = s2 - p2
                elif code == 2:  # half
                    out[target, 2, i, 0] = h0
                    out[target, 2, i, 1] = h1
                    out[target, 2, i, 2] = h2
                    out[target, 3, i, 0] = h0
                    out[target, 3, i, 1] = h1
                    out[target, 3, i, 2] = h2


_COMPILED: dict[str, Callable[..., None]] = {}


def compiled_loop() -> Callable[..., None] | None:
    """The numba-compiled loop, or ``None`` when numba is missing or disabled.

    The first call in a process imports numba (about 0.3 s) and compiles the loop, or loads
    it from numba's cache; compilation happens at the first evaluation, not here.
    """
    if not numba_enabled():
        return None
    if "loop" not in _COMPILED:
        try:
            import numba
        except ImportError:
            return None
        _COMPILED["loop"] = numba.njit(cache=True, nogil=True)(_fused_loop)
    return _COMPILED["loop"]


def kernel_name(environment: Environment) -> str:
    """Which path :func:`model_forces` takes: ``"numba"`` or ``"numpy"`` (without importing numba)."""
    from importlib.util import find_spec

    if kernel_parameters(environment) is None or not numba_enabled():
        return "numpy"
    return "numba" if "loop" in _COMPILED or find_spec("numba") is not None else "numpy"


def fused_model_forces(
    states: SegmentStates,
    params: KernelParameters,
    n_elements: int,
    epsilon: float,
    rule: str,
    models: Sequence[str],
    loop: Callable[..., None],
) -> dict[str, NodeForces]:
    """The models' node forces by the compiled loop; arguments as :func:`model_forces`.

    ``loop`` is the function :func:`compiled_loop` returns.
    """
    m = len(states)
    want = np.array([name in models for name in MODEL_NAMES], dtype=np.int64)
    rule_code = FUSED_RULES.get(rule, -1)
    out = np.empty((len(MODEL_NAMES), 4, m, 3))
    first = np.empty((2, m, 3))
    arrays = [
        np.ascontiguousarray(a, dtype=np.float64)
        for a in (
            states.upper_position,
            states.lower_position,
            states.upper_velocity,
            states.lower_velocity,
            states.diameter,
        )
    ]
    loop(
        *arrays,
        params.wind_code,
        params.wind,
        params.direction,
        params.density,
        params.cd,
        int(n_elements),
        float(epsilon),
        rule_code,
        want,
        out,
        first,
    )
    result: dict[str, NodeForces] = {}
    axis = states.axis if rule_code < 0 else None
    for name in models:
        k = _MODEL_INDEX[name]
        block = out[k]
        if name != "split" and axis is not None:
            source = 0 if name == "single" else 1
            load = SegmentLoad(total=block[0], first_moment=first[source])
            upper, lower = SPLIT_RULES[rule](load, axis)
            block[2], block[3] = upper, lower
        result[name] = NodeForces(total=block[0], moment=block[1], upper=block[2], lower=block[3])
    return result


def numpy_model_forces(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float,
    rule: str,
    models: Sequence[str],
    quadrature: QuadratureRule | None = None,
) -> dict[str, NodeForces]:
    """The models' node forces by :func:`~tetherdrag_cli.physics.models.evaluate_states` (numpy).

    The states are taken in runs of about :data:`NUMPY_ELEMENT_BUDGET` element evaluations,
    which bounds the memory of its (M, N_E, 3) temporaries; every state's result is the same
    as from a single call.
    """
    m = len(states)
    step = max(1, NUMPY_ELEMENT_BUDGET // (n_elements + 1))
    out = {name: [np.empty((m, 3)) for _ in range(4)] for name in models}
    for start in range(0, m, step):
        part = state_rows(states, start, start + step)
        quad = quadrature.take(slice(start, start + step)) if quadrature is not None else None
        ev = evaluate_states(
            part, environment, n_elements, epsilon, rule, models, reference=False, quadrature=quad
        )
        for name in models:
            forces = ev.models[name].forces
            for q, j in _QUANTITY_INDEX.items():
                out[name][j][start : start + len(part)] = forces.get(q)
    return {name: NodeForces(*arrays) for name, arrays in out.items()}


def model_forces(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    rule: str = DEFAULT_RULE,
    models: Sequence[str] = MODEL_NAMES,
    quadrature: QuadratureRule | None = None,
) -> dict[str, NodeForces]:
    """Total drag, moment and node forces of the note's models on ``M`` states.

    The same numbers as ``evaluate_states(..., reference=False)`` (to round-off), by the
    compiled loop where it covers the environment and numba is available, else by that function.

    Parameters
    ----------
    states : SegmentStates
        ``M`` segment states (positions [m], velocities [m/s], diameters [m]).
    environment : Environment
        Wind, air and drag-coefficient models.
    n_elements : int
        ``N_E`` of 'multi' (>= 1).
    epsilon : float
        Smooth-norm parameter ``eps`` of eqs. (8) and (9) [m/s, m].
    rule : str
        Split rule of 'single' and 'multi' (a key of ``SPLIT_RULES``); 'split' always halves.
    models : sequence of str
        Which of 'split', 'single', 'multi'.
    quadrature : QuadratureRule, optional
        The rule of 'multi', built for these states (default: the midpoint rule of
        ``n_elements``). Any rule other than the midpoint runs on the numpy path.

    Returns
    -------
    dict of str to NodeForces
        Per model: ``total`` [N], ``moment`` about the midpoint [N m], ``upper`` and
        ``lower`` node forces [N], each of shape (M, 3).

    Examples
    --------
    The note's worked example (16 N with one element, 21 N with four):

    >>> from tetherdrag_cli.physics.environment import Environment, UniformWind, UniformAir
    >>> from tetherdrag_cli.physics.drag_coefficient import ConstantDragCoefficient
    >>> env = Environment(UniformWind(0.0), UniformAir(2.0), ConstantDragCoefficient(1.0))
    >>> s = SegmentStates.from_arrays([0, 0, 1], [0, 0, 0], [-8, 0, 0], [0, 0, 0], 1.0)
    >>> f = model_forces(s, env, 4, epsilon=0.0)
    >>> float(f["split"].total[0, 0]), float(f["multi"].total[0, 0])
    (16.0, 21.0)
    """
    if rule not in SPLIT_RULES:
        raise ValueError(f"unknown split rule {rule!r}; known: {', '.join(SPLIT_RULES)}")
    unknown = [name for name in models if name not in _MODEL_INDEX]
    if unknown:
        raise ValueError(f"unknown model {unknown[0]!r}; known: {', '.join(MODEL_NAMES)}")
    if n_elements < 1:
        raise ValueError(f"n_elements must be >= 1, got {n_elements}")
    if quadrature is not None and (quadrature.name != "midpoint" or quadrature.per_state):
        return numpy_model_forces(states, environment, n_elements, epsilon, rule, models, quadrature)
    params = kernel_parameters(environment)
    loop = compiled_loop() if params is not None else None
    if params is None or loop is None:
        return numpy_model_forces(states, environment, n_elements, epsilon, rule, models)
    return fused_model_forces(states, params, n_elements, epsilon, rule, models, loop)
