"""The fast path: the note's three models fused into one compiled loop over states and elements.

For each state the loop computes the drag of ``N_E`` elements (eqs. 1-10) and of the one
element of 'split' and 'single', sums them into the total drag ``D`` and its first moment
``M1`` (:mod:`tetherdrag_cli.physics.elements`), and turns them into the moment about the midpoint
``tau = t x (M1 - D/2)`` and the node forces of the split rule, without a temporary array of
shape (M, N_E, 3). It is the same arithmetic, in the same order, as
:func:`~tetherdrag_cli.physics.elements.element_load` followed by :func:`~tetherdrag_cli.physics.models.node_forces`;
the tests hold the two to round-off (``tests/physics/test_fast.py``).

It covers the environments of the core: uniform, power-law and log wind, uniform air and a
constant drag coefficient with the note's drag law. :func:`kernel_parameters` returns ``None``
for anything else (an air model varying with height, a Reynolds-number drag coefficient, another
drag law), and :func:`model_forces` then evaluates the generic numpy path,
:func:`~tetherdrag_cli.physics.models.evaluate_states`, which supports every option. It does the same
when numba is not installed, or when the environment variable ``TETHERDRAG_NO_NUMBA`` is set to
a value other than ``""`` or ``"0"``.

The compiled loop is built by numba on first use and its object code cached by
:mod:`tetherdrag_cli.system.compiled`, which links it in later processes without importing
numba. The loop applies the split rules whose entry of
:data:`~tetherdrag_cli.physics.split.SPLIT_RULES` has a ``fused_code`` (``equivalent``, ``lever``
and ``half``); any other (the note's printed ``document`` rule, a registered one) is applied
afterwards to ``D`` and ``M1`` by its entry.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..system.compiled import KernelSpec, pointer
from ..system.compiled import load as load_kernel
from .elements import SegmentLoad
from .environment import Environment
from .models import MODEL_NAMES, ModelOptions, NodeForces, evaluate_with
from .quadrature import DEFAULT_QUADRATURE, QUADRATURES, QuadratureRule, evaluations, midpoint_rule
from .segment import SegmentStates
from .split import DEFAULT_RULE, SPLIT_RULES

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
        0 uniform, 1 power law, 2 log law (the profile's ``kernel_wind()``).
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


def _own_answer(model: Any, method: str) -> Any:
    """``model.method()`` if the model's own class defines ``method``, else ``None``: a subclass
    that does not restate it may behave differently."""
    return getattr(model, method)() if method in vars(type(model)) else None


def kernel_parameters(environment: Environment) -> KernelParameters | None:
    """The compiled loop's parameters of ``environment``, or ``None`` if it is not covered.

    Covered: a wind whose class defines ``kernel_wind()`` (uniform, power and log), an air whose
    class defines ``kernel_density()`` (uniform) and a drag coefficient whose class defines
    ``kernel_cd()`` (constant), each answering (not ``None``) and asked of the model's own class
    (not a subclass, which may behave differently); no environment fields beyond wind, air,
    drag coefficient and drag law, and the law, if the environment has one, the note's (class
    ``NoteLaw``, name ``"note"``).
    """
    fields = getattr(type(environment), "__dataclass_fields__", None)
    if fields is None or set(fields) - KNOWN_ENVIRONMENT_FIELDS:
        return None
    law = getattr(environment, "law", None)
    if law is not None and (type(law).__name__, getattr(law, "name", None)) != NOTE_LAW:
        return None
    drag = environment.drag_coefficient
    wind = _own_answer(environment.wind, "kernel_wind")
    density = _own_answer(environment.air, "kernel_density")
    cd = _own_answer(drag, "kernel_cd")
    if wind is None or density is None or cd is None or drag.needs_reynolds:
        return None
    code, numbers, direction = wind
    params = np.array(numbers, dtype=np.float64).reshape(4)
    return KernelParameters(
        int(code), params, np.asarray(direction, dtype=np.float64), float(density), float(cd)
    )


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


_COMPILED: dict[str, Any] = {}
_LOADING = threading.Lock()


#: States per block and rows of the scratch array of the compiled loop (``fast_kernel.BLOCK``
#: and ``fast_kernel.SCRATCH_ROWS``; a test holds them equal).
KERNEL_BLOCK = 64
KERNEL_SCRATCH_ROWS = 37
_P = ctypes.c_void_p
_I = ctypes.c_int64
_D = ctypes.c_double
#: The C arguments of the compiled loop (``fast_kernel.build_entry``).
ENTRY_ARGUMENTS = (_I, _P, _P, _P, _P, _P, _I, _P, _P, _D, _D, _I, _P, _P, _D, _I, _P, _P, _P, _P, _P, _P)
#: The compiled loop as a native kernel (:mod:`~tetherdrag_cli.system.compiled`).
FUSED_KERNEL = KernelSpec("fused-loop", f"{__package__}.fast_kernel", "build_entry", ENTRY_ARGUMENTS)
_ONE_RULE = np.array([[0.5], [1.0]])  # the node and weight of the one-element models


def _caller(function: Callable[..., None]) -> Callable[..., int]:
    """The compiled loop with numpy arrays: the arguments of ``fast_kernel.fused_loop`` without
    its ``one_rule`` and ``scratch``, checked so that the C function reads and writes only them;
    returns how many values written to ``out`` are not finite."""

    def loop(
        qu: NDArray[np.float64],
        ql: NDArray[np.float64],
        vu: NDArray[np.float64],
        vl: NDArray[np.float64],
        diameter: NDArray[np.float64],
        wind_code: int,
        wind: NDArray[np.float64],
        direction: NDArray[np.float64],
        density: float,
        cd: float,
        nodes: NDArray[np.float64],
        weights: NDArray[np.float64],
        epsilon: float,
        rule_code: int,
        want: NDArray[np.int64],
        out: NDArray[np.float64],
        first: NDArray[np.float64],
    ) -> int:
        m, k = len(qu), len(nodes)
        shapes = [
            (qu, (m, 3)), (ql, (m, 3)), (vu, (m, 3)), (vl, (m, 3)), (diameter, (m,)), (wind, (4,)),
            (direction, (3,)), (nodes, (k,)), (weights, (k,)), (out, (3, 4, m, 3)), (first, (2, m, 3)),
        ]  # fmt: skip
        for array, shape in shapes:
            if array.shape != shape or array.dtype != np.float64:
                raise ValueError(
                    f"compiled loop: an array of shape {array.shape} ({array.dtype}), not {shape}"
                )
        if want.shape != (3,) or want.dtype != np.int64:
            raise ValueError("compiled loop: want must be 3 int64")
        scratch = np.empty((KERNEL_SCRATCH_ROWS, KERNEL_BLOCK))
        status = np.zeros(1, dtype=np.int64)
        ptr = pointer
        function(
            m, ptr(qu), ptr(ql), ptr(vu), ptr(vl), ptr(diameter), int(wind_code), ptr(wind),
            ptr(direction), float(density), float(cd), k, ptr(nodes), ptr(weights), float(epsilon),
            int(rule_code), ptr(want), ptr(out), ptr(first), ptr(_ONE_RULE), ptr(scratch), ptr(status),
        )  # fmt: skip
        return int(status[0])

    return loop


def compiled_loop() -> Callable[..., int] | None:
    """The compiled loop, or ``None`` when numba is missing or disabled.

    Its machine code comes from this tool's cache by llvmlite, without importing numba (about
    0.05 s; :mod:`~tetherdrag_cli.system.compiled`); the first process compiles it with numba
    (a few seconds) and fills the cache.
    """
    if not numba_enabled():
        return None
    with _LOADING:
        if "loop" not in _COMPILED:
            if importlib.util.find_spec("numba") is None:
                return None
            try:
                kernel = load_kernel(FUSED_KERNEL)
            except ImportError:  # numba cannot compile it (said on stderr): the numpy path
                _COMPILED["loop"] = None  # type: ignore[assignment]
                return None
            _COMPILED["loop"] = _caller(kernel.function)
            _COMPILED["source"] = kernel.source  # type: ignore[assignment]
    return _COMPILED["loop"]


def warm_up(environment: Environment) -> str:
    """Import numba and load (or compile) the compiled loop now, with one state; returns
    :func:`kernel_name`. Meant for a thread that runs while the caller reads its input."""
    params = kernel_parameters(environment)
    if params is None or not numba_enabled():
        return "numpy"
    loop = compiled_loop()
    if loop is None:
        return "numpy"
    one = SegmentStates.from_arrays([0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1e-3)
    with _LOADING:
        fused_forces(one, params, ModelOptions(1, quadrature=midpoint_rule(1)), loop)
    return "numba"


def kernel_name(environment: Environment) -> str:
    """Which path :func:`model_forces` takes: ``"numba"`` or ``"numpy"`` (without importing numba)."""
    from importlib.util import find_spec

    if kernel_parameters(environment) is None or not numba_enabled():
        return "numpy"
    if "loop" in _COMPILED:
        return "numba" if _COMPILED["loop"] is not None else "numpy"
    return "numba" if find_spec("numba") is not None else "numpy"


def rule_arrays(quadrature: QuadratureRule) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The nodes and weights of ``quadrature`` as contiguous float64 arrays, checked.

    Raises ``ValueError`` unless they are two 1-D arrays of the same length >= 1, the nodes in
    [0, 1] and the weights positive and finite (node ``i``'s length smoothing is ``eps / w_i``).
    """
    nodes = np.ascontiguousarray(quadrature.nodes, dtype=np.float64)
    weights = np.ascontiguousarray(quadrature.weights, dtype=np.float64)
    if nodes.ndim != 1 or nodes.shape != weights.shape or nodes.size == 0:
        raise ValueError(
            f"quadrature {quadrature.name!r}: nodes and weights must be 1-D of one length, "
            f"got {nodes.shape} and {weights.shape}"
        )
    if not (np.all(np.isfinite(nodes)) and np.all((nodes >= 0.0) & (nodes <= 1.0))):
        raise ValueError(f"quadrature {quadrature.name!r}: nodes must lie in [0, 1]")
    if not (np.all(np.isfinite(weights)) and np.all(weights > 0.0)):
        raise ValueError(f"quadrature {quadrature.name!r}: weights must be positive and finite")
    return nodes, weights


def fused_forces(
    states: SegmentStates,
    params: KernelParameters,
    options: ModelOptions,
    loop: Callable[..., Any],
    status: list[int] | None = None,
) -> dict[str, NodeForces]:
    """The models' node forces by the compiled loop; ``options.quadrature`` a built rule, one
    for all states (:meth:`ModelOptions.with_rule`); ``status`` as :func:`model_forces`.

    ``loop`` is the function :func:`compiled_loop` returns. The loop applies a split rule with a
    ``fused_code`` itself; for any other it returns ``D`` and ``M1``, and the rule's entry of
    ``SPLIT_RULES`` is applied to them here.
    """
    quadrature = options.quadrature
    if not isinstance(quadrature, QuadratureRule):
        raise TypeError("the compiled loop takes a built quadrature rule (ModelOptions.with_rule)")
    m = len(states)
    want = np.array([name in options.models for name in MODEL_NAMES], dtype=np.int64)
    split = SPLIT_RULES[options.rule]
    rule_code = -1 if split.fused_code is None else split.fused_code
    nodes, weights = rule_arrays(quadrature)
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
    nonfinite = loop(
        *arrays,
        params.wind_code,
        params.wind,
        params.direction,
        params.density,
        params.cd,
        nodes,
        weights,
        float(options.epsilon),
        rule_code,
        want,
        out,
        first,
    )
    result: dict[str, NodeForces] = {}
    axis = states.axis if rule_code < 0 else None
    for name in options.models:
        k = _MODEL_INDEX[name]
        block = out[k]
        if name != "split" and axis is not None:
            source = 0 if name == "single" else 1
            load = SegmentLoad(total=block[0], first_moment=first[source])
            upper, lower = split(load, axis)
            block[2], block[3] = upper, lower
        result[name] = NodeForces(total=block[0], moment=block[1], upper=block[2], lower=block[3])
    if status is not None:  # the loop counted its own values; a rule applied here is not counted
        status.append(int(nonfinite) if axis is None else -1)
    return result


def numpy_forces(
    states: SegmentStates, environment: Environment, options: ModelOptions
) -> dict[str, NodeForces]:
    """The models' node forces by :func:`~tetherdrag_cli.physics.models.evaluate_with` (numpy).

    The states are taken in runs of about :data:`NUMPY_ELEMENT_BUDGET` element evaluations,
    which bounds the memory of its (M, N_E, 3) temporaries; every state's result is the same
    as from a single call. 'multi' is the rule of ``options`` built once for all the states
    (its nodes per state where it has them, as ``graded``), split by ``options.rule``.
    """
    m = len(states)
    built = _shared_rule(states, environment, options)
    per_call = (
        built.evaluations if built is not None else evaluations(str(options.quadrature), options.n_elements)
    )
    step = max(1, NUMPY_ELEMENT_BUDGET // (per_call + 1))
    out = {name: [np.empty((m, 3)) for _ in range(4)] for name in options.models}
    for start in range(0, m, step):
        part = state_rows(states, start, start + step)
        stop = start + len(part)
        rule = options.multi_rule(part, environment) if built is None else built.take(slice(start, stop))
        ev = evaluate_with(part, environment, options.with_rule(rule), reference=False)
        for name in options.models:
            forces = ev.models[name].forces
            for q, j in _QUANTITY_INDEX.items():
                out[name][j][start:stop] = forces.get(q)
    return {name: NodeForces(*arrays) for name, arrays in out.items()}


def _shared_rule(
    states: SegmentStates, environment: Environment, options: ModelOptions
) -> QuadratureRule | None:
    """The rule of 'multi' for all the states, or ``None`` for a state-dependent rule given by
    name: that one is built for each run of states (its nodes, (M, N), would otherwise take
    16 N bytes per state at once: 16 GB for a chunk of 1000 states at N = 10^6)."""
    quadrature = options.quadrature
    if isinstance(quadrature, str) and QUADRATURES.known(quadrature).state_dependent:
        return None
    return options.multi_rule(states, environment)


def model_forces(
    states: SegmentStates,
    environment: Environment,
    n_elements: int,
    epsilon: float = 1e-6,
    rule: str = DEFAULT_RULE,
    models: Sequence[str] = MODEL_NAMES,
    quadrature: str | QuadratureRule | None = None,
    status: list[int] | None = None,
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
        ``N_E`` of 'multi' (>= 1), the ``N`` its rule is built for when ``quadrature`` is a name.
    epsilon : float
        Smooth-norm parameter ``eps`` of eqs. (8) and (9) [m/s, m].
    rule : str
        Split rule of 'single' and 'multi' (a key of ``SPLIT_RULES``); 'split' always halves.
    models : sequence of str
        Which of 'split', 'single', 'multi'.
    quadrature : str or QuadratureRule, optional
        The nodes ``phi_i`` and weights ``w_i`` of 'multi', by name (a key of ``QUADRATURES``)
        or built; ``None`` is ``midpoint_rule(n_elements)``, the note's N_E elements. Node
        ``i``'s perpendicular length is smoothed by ``eps / w_i`` (``N_E eps`` for the midpoint
        rule). A rule whose nodes differ per state (``graded``, shape (M, K)) runs on the numpy path.
    status : list, optional
        If given, one number is appended: how many of the returned values are not finite
        (NaN or infinite), counted by the compiled loop as it writes them, or -1 where it was
        not counted (the numpy path, a split rule applied after the loop).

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
    options = ModelOptions(n_elements, epsilon, rule, tuple(models), quadrature or DEFAULT_QUADRATURE)
    return forces_with(states, environment, options, status)


def forces_with(
    states: SegmentStates, environment: Environment, options: ModelOptions, status: list[int] | None = None
) -> dict[str, NodeForces]:
    """:func:`model_forces` with its options in one object (parameters as there)."""
    quadrature = _shared_rule(states, environment, options)
    if quadrature is None:  # nodes per state (graded), built per run of states
        if status is not None:
            status.append(-1)
        return numpy_forces(states, environment, options)
    options = options.with_rule(quadrature)
    params = None
    if not quadrature.per_state:  # nodes per state (graded): the compiled loop takes one rule for all
        rule_arrays(quadrature)
        params = kernel_parameters(environment)
    loop = compiled_loop() if params is not None else None
    if params is None or loop is None:
        if status is not None:
            status.append(-1)
        return numpy_forces(states, environment, options)
    return fused_forces(states, params, options, loop, status)
