"""Split rules: two node forces that stand in for the drag distributed along a segment.

Every rule is a pure function ``rule(load, axis) -> (upper, lower)`` of the segment's
:class:`~tetherdrag_cli.physics.elements.SegmentLoad` (total drag ``D`` and first moment ``M1``, [N])
and its vector ``t = q_u - q_l`` [m], all of shape (M, 3); it returns the node forces
``F_u``, ``F_l`` [N], shape (M, 3), in the earth frame.

``SPLIT_RULES`` maps the names used in case files and on the command line to a
:class:`SplitEntry` each: the function, the criteria the rule is meant to satisfy (the check
command of :mod:`tetherdrag_cli.studies.checks` tests them from first principles), whether it
needs a tether frame, its code in the compiled loop and its CasADi form, if any. A new rule is
a function and one ``SPLIT_RULES.register(name, SplitEntry(...))``.

With ``tau = t x (M1 - D/2)`` the physical moment about the segment midpoint:

- ``equivalent``: the note's section 2.3 in corrected vector form (``docs/theory.md``),
  ``F_u = D/2 + (tau x e)/L``, ``F_l = D/2 - (tau x e)/L``. Sum ``D``, perpendicular moment
  ``tau``, equal axial shares.
- ``document``: the note's eq. (14) verbatim, applied to the note's own moment (eq. 11, the
  opposite sign) in the note's frame. Kept to show that it does not reproduce the moment.
- ``lever``: ``F_u = M1``, ``F_l = D - M1``, as the public awebox toolbox's 'multi' model
  (commit 03adf95). Sum and perpendicular moment, axial force shared by lever.
- ``half``: ``D/2`` to each node (the note's 'split').
- ``awebox-equivalent``: the public awebox toolbox's 'equivalent' model (commit 03adf95, marked
  there as a verification option) as it is coded: awebox's moment (arm ``qbar - qbar_e``, the
  note's eq. 11 sign) in its frame, with the moment columns of its inverse matrix exchanged.
  Kept to show that, like ``document``, it does not reproduce the moment it promises.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameUndefinedError
from .elements import SegmentLoad
from .registry import Registry

Forces = tuple[NDArray[np.float64], NDArray[np.float64]]
SplitRule = Callable[[SegmentLoad, NDArray[np.float64]], Forces]

#: Below this ``|e_z,T x y|``, the note's frame is taken as undefined (tether parallel to y).
FRAME_TOLERANCE = 1e-9


def _length(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.linalg.norm(axis, axis=-1, keepdims=True)


def equivalent_split(load: SegmentLoad, axis: NDArray[np.float64]) -> Forces:
    """Corrected equivalent split of the note's section 2.3 [N].

    ``F_u = D/2 + (tau x e)/L`` and ``F_l = D/2 - (tau x e)/L`` with the physical moment
    ``tau = t x (M1 - D/2)`` [N m], the unit axis ``e = t/L`` and the length ``L`` [m]. The unique
    pair with ``F_u + F_l = D``, moment ``tau`` about the midpoint perpendicular to the tether,
    and ``F_u . e = F_l . e`` (derivation in ``docs/theory.md``). Needs no frame.

    Examples
    --------
    >>> load = SegmentLoad(np.array([[2.0, 0, 0]]), np.array([[1.5, 0, 0]]))
    >>> up, low = equivalent_split(load, np.array([[0, 0, 10.0]]))
    >>> up.tolist(), low.tolist()
    ([[1.5, 0.0, 0.0]], [[0.5, 0.0, 0.0]])
    """
    length = _length(axis)
    unit = axis / length
    tau = load.moment(axis)
    offset = np.cross(tau, unit) / length
    half = 0.5 * load.total
    return half + offset, half - offset


def lever_split(load: SegmentLoad, axis: NDArray[np.float64]) -> Forces:
    """Lever rule of the public awebox toolbox's 'multi' model [N].

    ``F_u = sum phi_e D_e = M1`` and ``F_l = sum (1 - phi_e) D_e = D - M1``; ``axis`` is unused.
    """
    return load.first_moment.copy(), load.total - load.first_moment


def half_split(load: SegmentLoad, axis: NDArray[np.float64]) -> Forces:
    """Half of the total drag to each node, the note's 'split' [N]; ``axis`` is unused."""
    half = 0.5 * load.total
    return half, half.copy()


#: The earth's ``y`` axis, from which both tether frames take their ``e_x`` [-].
_Y = np.array([0.0, 1.0, 0.0])


def _frame_x(cross: NDArray[np.float64], whose: str, m: int) -> NDArray[np.float64]:
    """``e_x`` of a tether frame: the cross product of ``y`` and the tether's axis, normalised;
    :class:`FrameUndefinedError` where it vanishes (the tether parallel to ``y``)."""
    norm = np.linalg.norm(cross, axis=-1, keepdims=True)
    bad = np.flatnonzero(norm[:, 0] < FRAME_TOLERANCE)
    if bad.size:
        raise FrameUndefinedError(
            f"{whose} tether frame is undefined: the tether is parallel to y"
            + (f" (state {int(bad[0])})" if m > 1 else "")
        )
    return cross / norm


def note_frame(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """The note's tether frame ``R_T = [e_x, e_y, e_z]`` (section 2.1), shape (M, 3, 3).

    ``e_z`` points from the upper node to the lower (``-t/L``), ``e_x = (e_z x y)/|e_z x y|`` is
    perpendicular to the tether and to ``y``, and ``e_y = e_z x e_x`` completes the right-handed
    frame. The columns of each matrix are the unit vectors.

    Raises
    ------
    FrameUndefinedError
        When a tether is parallel to ``y`` (``|e_z x y| < FRAME_TOLERANCE``).
    """
    ez = -axis / _length(axis)
    ex = _frame_x(np.cross(ez, _Y), "the note's", len(axis))
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez], axis=-1)


def document_split(load: SegmentLoad, axis: NDArray[np.float64]) -> Forces:
    """The note's eqs. (13)-(20) verbatim: the printed inverse matrix (14) [N].

    The drag and the note's moment ``tau_note = sum (qbar - qbar_e) x D_e = -tau`` (eq. 11 as
    printed) are expressed in the note's frame (eqs. 16-19), multiplied by the printed
    ``A^-1`` (eq. 14), and rotated back (eq. 20). The printed matrix ties ``tau_x`` to the
    x-forces and ``tau_y`` to the y-forces, so the result does not reproduce the moment; this
    rule exists to show that (``docs/theory.md``).

    Raises
    ------
    FrameUndefinedError
        When a tether is parallel to ``y``, where the note's frame is undefined.
    """
    frame = note_frame(axis)
    length = _length(axis)[:, 0]
    tau_note = -load.moment(axis)
    d = np.einsum("mki,mk->mi", frame, load.total)
    tau = np.einsum("mki,mk->mi", frame, tau_note)
    zero = np.zeros_like(length)
    rhs = np.stack([d[:, 0], d[:, 1], d[:, 2], tau[:, 0], tau[:, 1], zero], axis=-1)
    a_inv = np.zeros((len(axis), 6, 6))
    a_inv[:, 0, 0] = a_inv[:, 1, 1] = a_inv[:, 2, 2] = 0.5
    a_inv[:, 3, 0] = a_inv[:, 4, 1] = a_inv[:, 5, 2] = 0.5
    a_inv[:, 0, 3] = a_inv[:, 1, 4] = 1.0 / length
    a_inv[:, 3, 3] = a_inv[:, 4, 4] = -1.0 / length
    a_inv[:, 2, 5] = 0.5
    a_inv[:, 5, 5] = -0.5
    f = np.einsum("mij,mj->mi", a_inv, rhs)
    upper = np.einsum("mik,mk->mi", frame, f[:, :3])
    lower = np.einsum("mik,mk->mi", frame, f[:, 3:])
    return upper, lower


def awebox_frame(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """The tether frame of awebox's 'equivalent' model, ``[e_x, e_y, e_z]``, shape (M, 3, 3).

    ``e_x = (y x t)/|y x t|``, ``e_z = t/L`` (from the lower node to the upper) and
    ``e_y = (e_z x e_x)/|e_z x e_x|``: a right-handed frame (columns the unit vectors). It is
    not the note's frame (whose ``e_z`` points from upper to lower).

    Raises
    ------
    FrameUndefinedError
        When a tether is parallel to ``y`` (``|e_z x y| < FRAME_TOLERANCE``).
    """
    ez = axis / _length(axis)
    ex = _frame_x(np.cross(_Y, ez), "awebox's", len(axis))
    ey = np.cross(ez, ex)
    ey = ey / np.linalg.norm(ey, axis=-1, keepdims=True)
    return np.stack([ex, ey, ez], axis=-1)


def awebox_equivalent_split(load: SegmentLoad, axis: NDArray[np.float64]) -> Forces:
    """awebox's 'equivalent' model as coded (commit 03adf95) [N].

    ``F_u = D/2 + (M_y e_x + M_x e_y)/L`` and ``F_l = D/2 - (M_y e_x + M_x e_y)/L``, with
    ``M_x = M . e_x``, ``M_y = M . e_y`` the components in :func:`awebox_frame` of awebox's
    moment ``M = sum_e (qbar - qbar_e) x D_e = -tau`` [N m] (its ``z`` component set to zero).
    The node forces' moment about the midpoint is ``t x (M_y e_x + M_x e_y)/L =
    -M_x e_x + M_y e_y``, where ``tau_perp = -M_x e_x - M_y e_y`` is needed: the part along
    ``e_y`` comes out reversed, a moment residual of ``2 |tau . e_y| / (|D| L)``
    (``docs/checks.md``). Sum and equal axial shares hold.

    Raises
    ------
    FrameUndefinedError
        When a tether is parallel to ``y``, where awebox's frame is undefined.

    Examples
    --------
    The note's worked example (tether along z, drag along x, ``N_E = 4``): ``D = (21, 0, 0)``,
    ``tau = (0, 5, 0)``, so ``M_y = -5``: the lower node gets the larger share, the wrong way round.

    >>> load = SegmentLoad(np.array([[21.0, 0, 0]]), np.array([[15.5, 0, 0]]))
    >>> up, low = awebox_equivalent_split(load, np.array([[0, 0, 1.0]]))
    >>> up.tolist(), low.tolist()
    ([[5.5, 0.0, 0.0]], [[15.5, 0.0, 0.0]])
    """
    frame = awebox_frame(axis)
    length = _length(axis)
    m = -load.moment(axis)  # awebox's arm qbar - qbar_e
    mx = np.einsum("mk,mk->m", m, frame[:, :, 0])[:, None]
    my = np.einsum("mk,mk->m", m, frame[:, :, 1])[:, None]
    offset = (my * frame[:, :, 0] + mx * frame[:, :, 1]) / length
    half = 0.5 * load.total
    return half + offset, half - offset


def _equivalent_symbolic(ca: Any, total: Any, first: Any, axis: Any) -> tuple[Any, Any]:
    """:func:`equivalent_split` on CasADi 3-vectors: ``D/2 +- (tau x e)/L``, ``tau = t x (M1 - D/2)``."""
    length = ca.sqrt(ca.dot(axis, axis))
    tau = ca.cross(axis, first - 0.5 * total)
    offset = ca.cross(tau, axis / length) / length
    return 0.5 * total + offset, 0.5 * total - offset


def _lever_symbolic(ca: Any, total: Any, first: Any, axis: Any) -> tuple[Any, Any]:
    """:func:`lever_split` on CasADi 3-vectors: ``M1`` and ``D - M1``."""
    return first, total - first


def _half_symbolic(ca: Any, total: Any, first: Any, axis: Any) -> tuple[Any, Any]:
    """:func:`half_split` on CasADi 3-vectors: ``D/2`` to each node."""
    return 0.5 * total, 0.5 * total


#: The codes of the rules the compiled loop (:mod:`~tetherdrag_cli.physics.fast_kernel`)
#: applies itself; a :class:`SplitEntry` may name one only if its function is that rule.
FUSED_CODES = {"equivalent": 0, "lever": 1, "half": 2}


@dataclass(frozen=True)
class SplitEntry:
    """What the code asks of a split rule (an entry of :data:`SPLIT_RULES`).

    Parameters
    ----------
    function : callable
        ``function(load, axis) -> (upper, lower)`` [N], as the rules of this module.
    promises : frozenset of str
        The criteria the rule is meant to satisfy, of ``"force"``, ``"moment"``, ``"axial"``
        (the check command tests them: :mod:`tetherdrag_cli.studies.checks`).
    needs_frame : bool
        Whether the rule needs a tether frame, undefined for a tether parallel to y (it raises
        :class:`~tetherdrag_cli.errors.FrameUndefinedError` there; batch names the row first).
    fused_code : int, optional
        The code of the same rule in the compiled loop (a value of :data:`FUSED_CODES`);
        ``None``: the loop returns ``D`` and ``M1`` and ``function`` is applied to them.
    symbolic : callable, optional
        ``symbolic(ca, total, first_moment, axis) -> (upper, lower)`` on CasADi 3-vectors (``ca``
        the casadi module), for the CasADi export; ``None``: not exported.
    unexported_reason : str
        Why the rule is not exported, added to the export's message.
    power_match : str
        When the node forces do the same work as the distributed drag, in words (the check
        command reports it).
    """

    function: SplitRule
    promises: frozenset[str]
    needs_frame: bool = False
    fused_code: int | None = None
    symbolic: Callable[..., tuple[Any, Any]] | None = None
    unexported_reason: str = ""
    power_match: str = "not stated"

    def __post_init__(self) -> None:
        unknown = set(self.promises) - {"force", "moment", "axial"}
        if unknown:
            raise ValueError(
                f"a split rule promises force, moment or axial, not {', '.join(sorted(unknown))}"
            )
        if self.fused_code is not None and self.fused_code not in FUSED_CODES.values():
            raise ValueError(f"fused_code {self.fused_code!r} is none of the compiled loop's {FUSED_CODES}")

    @property
    def exportable(self) -> bool:
        """Whether the CasADi export covers the rule."""
        return self.symbolic is not None

    def __call__(self, load: SegmentLoad, axis: NDArray[np.float64]) -> Forces:
        """The node forces of ``load`` on segments of vector ``axis`` [N]: ``function(load, axis)``."""
        return self.function(load, axis)


_ALL = frozenset({"force", "moment", "axial"})

#: Split rules by name (``[models] rule``, ``--rule``), each a :class:`SplitEntry`;
#: ``SPLIT_RULES.register(name, SplitEntry(...))`` adds one. ``SPLIT_RULES[name](load, axis)``
#: applies the rule.
SPLIT_RULES: Registry[SplitEntry] = Registry(
    "split rule",
    {
        "equivalent": SplitEntry(
            equivalent_split,
            _ALL,
            fused_code=FUSED_CODES["equivalent"],
            symbolic=_equivalent_symbolic,
            power_match="only when the segment length is constant, e.(dq_u - dq_l) = 0, or (M1 - D/2).e = 0",
        ),
        "document": SplitEntry(
            document_split,
            _ALL,
            needs_frame=True,
            unexported_reason="the note's eq. 14 verbatim fails the moment check",
            power_match="not in general (the printed matrix does not reproduce the moment)",
        ),
        "lever": SplitEntry(
            lever_split,
            frozenset({"force", "moment"}),
            fused_code=FUSED_CODES["lever"],
            symbolic=_lever_symbolic,
            power_match="always: F_u = M1 are the consistent nodal loads of the linear velocity field",
        ),
        "half": SplitEntry(
            half_split,
            frozenset({"force", "axial"}),
            fused_code=FUSED_CODES["half"],
            symbolic=_half_symbolic,
            power_match="only when M1 = D/2 (N_E = 1, or drag symmetric about the midpoint)",
        ),
        "awebox-equivalent": SplitEntry(
            awebox_equivalent_split,
            _ALL,
            needs_frame=True,
            power_match="not in general (its matrix reverses one component of the moment)",
        ),
    },
)

#: The criteria each rule is meant to satisfy (a live view of the entries' ``promises``).
RULE_PROMISES: Mapping[str, frozenset[str]] = SPLIT_RULES.attribute("promises")

#: The rules that need a tether frame (a live view of the entries' ``needs_frame``).
FRAME_RULES = SPLIT_RULES.names_where(lambda entry: entry.needs_frame)

#: The rule used by 'single' and 'multi' unless a case or the command line says otherwise.
DEFAULT_RULE = "equivalent"
