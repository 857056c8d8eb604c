"""Reading trajectories exported by the awebox toolbox (``trial.write_to_csv``).

The export is a CSV file with one row per instant and one column per scalar. What is read:

- ``time`` [s], strictly increasing;
- ``x_q{node}{parent}_{0,1,2}`` [m] and ``x_dq{node}{parent}_{0,1,2}`` [m/s]: position and
  velocity of every tethered node; node 0 is the ground station, at the origin and at rest;
- ``theta_diam_t_0`` / ``theta_diam_s_0`` [m]: main- and secondary-tether diameters, written in
  the first row only (awebox leaves them empty afterwards);
- ``nodes``, ``parent``, ``kites``: row ``k`` holds the ``k``-th entry of the parent map and of
  the kite list (empty below); used to split ``{node}{parent}`` names and to tell kites;
- ``outputs_tether_aero_{model}_{upper,lower}{node}_{0,1,2}`` [N]: awebox's own tether-drag node
  forces on the segment ending at ``node``, when present (here or in a companion file with a
  ``time`` column): ``split``, ``multi``, ``equivalent``, ``trivial``, ``kite_only`` and
  ``homotopy`` (the model in use) in a recent awebox; an export may hold any subset;
- ``outputs_aerodynamics_{dyn_pressure,alpha,airspeed}{kite}_0`` and
  ``outputs_aerodynamics_{ehat_chord,ehat_span}{kite}_{0,1,2}``: each kite's dynamic pressure
  [Pa], angle of attack [rad], airspeed [m/s] and body axes, which awebox's ``kite_only`` model
  uses; read when all are present (``airspeed`` may be replaced by ``air_velocity``);
- ``z_lambda{node}{parent}_0`` [N/m]: the multiplier of the tether ``{node}{parent}``'s length
  constraint, read for every segment that has one (optional); ``x_dl_t_0`` [m/s]: the main
  tether's reel-out speed (optional). The tension at the upper node is
  ``lambda |q_u - q_l|`` [N] (:data:`TENSION_CONVENTION`).

awebox's tension (awebox/awebox, commit 036222e8): the holonomic constraint of a segment is
``c = 1/2 (|q_u - q_l|^2 - l^2)`` (``mdl/lagr_dyn_dir/holonomics.py``,
``get_tether_length_constraint``), the Lagrangian ``L = T - V - lambda c``
(``mdl/lagr_dyn_dir/lagr_dyn.py``, ``get_dynamics``), so the constraint pulls the upper node with
``-lambda (q_u - q_l)``: a tension of magnitude ``lambda |q_u - q_l|`` (``mdl/dynamics.py``,
``tether_stress_inequality``: ``tension = z['lambda' + str(n) + str(parent)] * seg_length`` with
``seg_length = |q_node - q_parent|`` from ``mdl/aero/tether_dir/tether_aero.py``,
``get_tether_segment_properties``; written to ``outputs_local_performance_tether_force{node}{parent}_0``).
It is the axial force of the massless link of awebox's lumped model: the tether's mass (its
kinetic and potential energy as a straight rod, half of its weight on each node) and its drag
(the model's node forces) are lumped on the nodes, not in this tension.

Segments: one per tethered node, from its parent (lower node) to it (upper node). Main tether:
the segments from the ground and those between intermediate nodes; secondary tether: the
segments ending at a kite whose parent is not the ground (a dual-kite system's two short
tethers). Columns it does not know are ignored; missing or malformed ones raise
:class:`~tetherdrag_cli.errors.InputError` naming the column (and the row).
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, excerpt
from ..physics.awebox_models import KiteAerodynamics
from ..physics.plausibility import MAX_REPRESENTABLE
from ..physics.segment import SegmentStates
from .inputs import MAX_EXPORT_BYTES, read_input_text

_POSITION = re.compile(r"^x_q(\d+)_([012])$")
_OUTPUT = re.compile(r"^outputs_tether_aero_([a-z_]+?)_(upper|lower)(\d+)_([012])$")
#: The column of a segment's multiplier (``{name}``: awebox's ``{node}{parent}``).
MULTIPLIER_COLUMN = "z_lambda{name}_0"
#: The main tether's reel-out speed ``dl_t`` [m/s].
REEL_SPEED_COLUMN = "x_dl_t_0"
#: How the tension at a segment's upper node follows from awebox's multiplier.
TENSION_CONVENTION = "lambda |q_u - q_l| (awebox's tether_force output)"


@dataclass(frozen=True)
class Segment:
    """One tether segment of an awebox architecture.

    Parameters
    ----------
    node, parent : int
        The upper node and its parent, the lower node (0: the ground station).
    kind : str
        'main' or 'secondary': which diameter parameter applies.
    diameter : float
        Tether diameter [m].
    kite : bool
        Whether the upper node is a kite.
    """

    node: int
    parent: int
    kind: str
    diameter: float
    kite: bool = False

    @property
    def name(self) -> str:
        """awebox's name of the segment, ``{node}{parent}`` (e.g. '10')."""
        return f"{self.node}{self.parent}"


@dataclass(frozen=True)
class Trajectory:
    """A trajectory read from an awebox export.

    Parameters
    ----------
    path : str
        The export file.
    time : ndarray, shape (T,)
        Time of every row [s].
    segments : list of Segment
        The architecture, ordered by node.
    positions, velocities : dict of int to ndarray, shape (T, 3)
        Node positions [m] and velocities [m/s]; node 0 is the ground, at rest at the origin.
    awebox_forces : dict
        awebox's own tether-drag outputs: ``{(model, node): {"upper": (T, 3), "lower": (T, 3)}}``
        [N], for each model it exported (e.g. 'multi', 'split').
    kite_aerodynamics : dict of int to KiteAerodynamics
        The aerodynamics outputs of each kite whose export holds all of them (see the module
        docstring); absent kites are missing.
    multipliers : dict of int to ndarray, shape (T,)
        awebox's multiplier ``lambda`` of each segment's length constraint (by upper node)
        [N/m], for the segments whose ``z_lambda{node}{parent}_0`` column the export has.
    tensions : dict of int to ndarray, shape (T,)
        The tension at the upper node of those segments, ``lambda |q_u - q_l|`` [N].
    reel_speed : ndarray, shape (T,), or None
        The main tether's reel-out speed ``dl_t`` [m/s] (positive: reel-out), when exported.
    """

    path: str
    time: NDArray[np.float64]
    segments: list[Segment]
    positions: dict[int, NDArray[np.float64]]
    velocities: dict[int, NDArray[np.float64]]
    awebox_forces: dict[tuple[str, int], dict[str, NDArray[np.float64]]] = field(default_factory=dict)
    kite_aerodynamics: dict[int, KiteAerodynamics] = field(default_factory=dict)
    multipliers: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    tensions: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    reel_speed: NDArray[np.float64] | None = None

    def states(self, segment: Segment) -> SegmentStates:
        """The segment's states at every instant, shape (T, 3) arrays."""
        return SegmentStates.from_arrays(
            self.positions[segment.node],
            self.positions[segment.parent],
            self.velocities[segment.node],
            self.velocities[segment.parent],
            segment.diameter,
        )


#: Longest numeric cell read [characters]: a float64 needs at most 24 (``-1.2345678901234567e-308``).
MAX_CELL_CHARS = 100
#: Largest node number of the ``nodes``, ``parent`` and ``kites`` columns.
MAX_NODE_NUMBER = 1_000_000


def _read_table(path: str) -> tuple[list[str], list[list[str]]]:
    text = read_input_text(path, "an awebox CSV export", MAX_EXPORT_BYTES)
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        rows = list(reader)
    except csv.Error as exc:  # a field beyond the csv module's limit (131072 characters)
        raise InputError(path, f"line {reader.line_num}", f"not a readable CSV file ({exc})") from None
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise InputError(path, "", "file is empty")
    header = [c.strip() for c in rows[0]]
    seen: set[str] = set()
    for name in header:
        if name and name in seen:  # which of the two columns holds the data is not known
            raise InputError(path, f"column {excerpt(name)}", "appears twice in the header")
        seen.add(name)
    body = [r for r in rows[1:] if any(cell.strip() for cell in r)]
    if not body:
        raise InputError(path, "", "no data rows below the header")
    return header, body


def _column(path: str, header: list[str], body: list[list[str]], name: str) -> NDArray[np.float64]:
    """A numeric column, every row filled and finite."""
    if name not in header:
        raise InputError(path, f"column {name}", "missing")
    j = header.index(name)
    out = np.empty(len(body))
    for i, row in enumerate(body):
        cell = row[j].strip() if j < len(row) else ""
        _check_length(path, name, i + 2, cell)
        try:
            value = float(cell)
        except ValueError:
            raise InputError(
                path,
                f"column {name}, row {i + 2}",
                f"not a number: {excerpt(cell)}" if cell else "empty cell",
            ) from None
        if not math.isfinite(value):
            raise InputError(path, f"column {name}, row {i + 2}", f"not finite: {excerpt(cell)}")
        out[i] = value
    beyond = np.flatnonzero(~(np.abs(out) <= MAX_REPRESENTABLE))
    if beyond.size:  # refused before any overflow inside the models
        i = int(beyond[0])
        raise InputError(path, f"column {name}, row {i + 2}", _beyond(float(out[i])))
    return out


def _beyond(value: float) -> str:
    """Why a number beyond ``MAX_REPRESENTABLE`` is refused."""
    return (
        f"{value:g} is beyond {MAX_REPRESENTABLE:g} in magnitude, the largest the models compute "
        "without overflowing float64"
    )


def _check_length(path: str, name: str, row: int, cell: str) -> None:
    """Refuse a cell longer than any number's text (``MAX_CELL_CHARS``), before it is parsed."""
    if len(cell) > MAX_CELL_CHARS:
        raise InputError(
            path,
            f"column {name}, row {row}",
            f"a cell of {len(cell)} characters (a number takes at most {MAX_CELL_CHARS})",
        )


def _first_row(path: str, header: list[str], body: list[list[str]], name: str) -> float | None:
    if name not in header:
        return None
    j = header.index(name)
    cell = body[0][j].strip() if j < len(body[0]) else ""
    _check_length(path, name, 2, cell)
    try:
        value = float(cell)
    except ValueError:
        raise InputError(path, f"column {name}, row 2", f"not a number: {excerpt(cell)}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise InputError(path, f"column {name}, row 2", f"must be a positive diameter, got {value:g}")
    return value


def _list_column(path: str, header: list[str], body: list[list[str]], name: str) -> list[int] | None:
    """The node numbers of column ``name`` (``nodes``, ``parent``, ``kites``) from the first row
    down to its first empty cell; None without the column. Each must be an integer from 0 to
    :data:`MAX_NODE_NUMBER` (``1`` or ``1.0``)."""
    if name not in header:
        return None
    j = header.index(name)
    out = []
    for i, row in enumerate(body):
        cell = row[j].strip() if j < len(row) else ""
        if not cell:
            break
        _check_length(path, name, i + 2, cell)
        try:
            value = float(cell)
        except ValueError:
            value = math.nan
        if not (value.is_integer() and 0 <= value <= MAX_NODE_NUMBER):
            raise InputError(
                path,
                f"column {name}, row {i + 2}",
                f"must be a node number (an integer from 0 to {MAX_NODE_NUMBER}), got {cell!r}",
            )
        out.append(int(value))
    return out


def _architecture(
    path: str, header: list[str], body: list[list[str]]
) -> tuple[list[tuple[int, int]], set[int]]:
    names = sorted({m.group(1) for c in header if (m := _POSITION.match(c))})
    if not names:
        raise InputError(path, "column x_q{node}{parent}_0", "missing: no node positions found")
    nodes = _list_column(path, header, body, "nodes")
    parents = _list_column(path, header, body, "parent")
    parent_map: dict[int, int] = {}
    if nodes and parents and len(nodes) == len(parents):
        parent_map = dict(zip(nodes, parents, strict=True))
    pairs = []
    for name in names:
        match = [(n, p) for n, p in parent_map.items() if f"{n}{p}" == name]
        if match:
            pairs.append(match[0])
        elif len(name) == 2:
            pairs.append((int(name[0]), int(name[1])))
        else:
            raise InputError(
                path,
                f"column x_q{name}_0",
                "cannot split the name into node and parent (no nodes/parent columns)",
            )
    kites = _list_column(path, header, body, "kites")
    if not kites:
        parents_set = {p for _, p in pairs}
        kites = [n for n, _ in pairs if n not in parents_set]
    known = {0} | {n for n, _ in pairs}
    for n, p in pairs:
        if p not in known:
            raise InputError(path, f"column x_q{n}{p}_0", f"parent node {p} has no position columns")
    return sorted(pairs), set(kites)


def _awebox_outputs(
    path: str, header: list[str], body: list[list[str]], time: NDArray[np.float64]
) -> dict[tuple[str, int], dict[str, NDArray[np.float64]]]:
    found: dict[tuple[str, int], dict[str, list[str]]] = {}
    for c in header:
        m = _OUTPUT.match(c)
        if m:
            model, side, node, _ = m.groups()
            found.setdefault((model, int(node)), {}).setdefault(side, []).append(c)
    out = {}
    for key, sides in found.items():
        if set(sides) != {"upper", "lower"} or any(len(v) != 3 for v in sides.values()):
            continue
        out[key] = {
            side: np.stack([_column(path, header, body, c) for c in sorted(cols)], axis=-1)
            for side, cols in sides.items()
        }
    return out


#: The kite aerodynamics columns awebox's 'kite_only' model needs (``{k}``: the kite node).
KITE_AERODYNAMICS_COLUMNS = (
    "outputs_aerodynamics_dyn_pressure{k}_0",
    "outputs_aerodynamics_alpha{k}_0",
    "outputs_aerodynamics_ehat_chord{k}_{{0,1,2}}",
    "outputs_aerodynamics_ehat_span{k}_{{0,1,2}}",
    "outputs_aerodynamics_airspeed{k}_0",
)


def _kite_aerodynamics(
    path: str, header: list[str], body: list[list[str]], kite: int
) -> KiteAerodynamics | None:
    prefix = "outputs_aerodynamics_"
    scalars = [f"{prefix}{name}{kite}_0" for name in ("dyn_pressure", "alpha")]
    vectors = [f"{prefix}{name}{kite}" for name in ("ehat_chord", "ehat_span")]
    needed = scalars + [f"{v}_{k}" for v in vectors for k in range(3)]
    if any(c not in header for c in needed):
        return None

    def vector(name: str) -> NDArray[np.float64]:
        return np.stack([_column(path, header, body, f"{name}_{k}") for k in range(3)], axis=-1)

    if f"{prefix}airspeed{kite}_0" in header:
        airspeed = _column(path, header, body, f"{prefix}airspeed{kite}_0")
    elif all(f"{prefix}air_velocity{kite}_{k}" in header for k in range(3)):
        airspeed = np.linalg.norm(vector(f"{prefix}air_velocity{kite}"), axis=-1)
    else:
        return None
    return KiteAerodynamics(
        dynamic_pressure=_column(path, header, body, scalars[0]),
        alpha=_column(path, header, body, scalars[1]),
        ehat_chord=vector(vectors[0]),
        ehat_span=vector(vectors[1]),
        airspeed=airspeed,
    )


def read_awebox_csv(path: str | Path, companion: str | Path | None = None) -> Trajectory:
    """Read an awebox ``write_to_csv`` export.

    Parameters
    ----------
    path : str or Path
        The export.
    companion : str or Path, optional
        A second CSV with a ``time`` column and ``outputs_tether_aero_*`` columns (awebox's own
        tether-drag outputs), whose times must equal the export's.

    Returns
    -------
    Trajectory

    Raises
    ------
    InputError
        Missing or malformed columns (named, with the row), an empty file, time not increasing.

    Examples
    --------
    >>> traj = read_awebox_csv("tests/data/awebox-single-kite.csv")
    >>> [(s.name, s.kind, round(s.diameter, 6)) for s in traj.segments], len(traj.time)
    ([('10', 'main', 0.004434)], 400)
    """
    source = str(path)
    header, body = _read_table(source)
    time = _column(source, header, body, "time")
    steps = np.diff(time)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0])
        raise InputError(
            source, f"column time, row {i + 3}", f"time not increasing ({time[i]:g} then {time[i + 1]:g})"
        )
    pairs, kites = _architecture(source, header, body)
    diam_t = _first_row(source, header, body, "theta_diam_t_0")
    diam_s = _first_row(source, header, body, "theta_diam_s_0")
    for name, diameter in (("theta_diam_t_0", diam_t), ("theta_diam_s_0", diam_s)):
        if diameter is not None and diameter > MAX_REPRESENTABLE:
            raise InputError(source, f"column {name}, row 2", _beyond(diameter))
    positions = {0: np.zeros((len(time), 3))}
    velocities = {0: np.zeros((len(time), 3))}
    segments = []
    for node, parent in pairs:
        name = f"{node}{parent}"
        positions[node] = np.stack(
            [_column(source, header, body, f"x_q{name}_{k}") for k in range(3)], axis=-1
        )
        velocities[node] = np.stack(
            [_column(source, header, body, f"x_dq{name}_{k}") for k in range(3)], axis=-1
        )
        kind = "secondary" if node in kites and parent != 0 else "main"
        diameter = diam_s if kind == "secondary" else diam_t
        column = "theta_diam_s_0" if kind == "secondary" else "theta_diam_t_0"
        if diameter is None:
            raise InputError(
                source, f"column {column}", f"missing: needed for the {kind} tether segment {name}"
            )
        segments.append(Segment(node, parent, kind, diameter, node in kites))
    for node, _ in pairs:
        length = np.linalg.norm(positions[node] - positions[dict(pairs)[node]], axis=-1)
        if np.any(length == 0.0):
            i = int(np.flatnonzero(length == 0.0)[0])
            raise InputError(
                source, f"column x_q{node}{dict(pairs)[node]}_0, row {i + 2}", "zero-length segment"
            )
    outputs = _awebox_outputs(source, header, body, time)
    if companion is not None:
        csrc = str(companion)
        cheader, cbody = _read_table(csrc)
        ctime = _column(csrc, cheader, cbody, "time")
        if ctime.shape != time.shape or not np.allclose(ctime, time, rtol=1e-12, atol=1e-12):
            raise InputError(csrc, "column time", f"does not match the times of {source}")
        outputs.update(_awebox_outputs(csrc, cheader, cbody, ctime))
    aerodynamics = {}
    for kite in sorted(kites):
        found = _kite_aerodynamics(source, header, body, kite)
        if found is not None:
            aerodynamics[kite] = found
    multipliers = {
        s.node: _column(source, header, body, MULTIPLIER_COLUMN.format(name=s.name))
        for s in segments
        if MULTIPLIER_COLUMN.format(name=s.name) in header
    }
    tensions = {
        node: lam * np.linalg.norm(positions[node] - positions[dict(pairs)[node]], axis=-1)
        for node, lam in multipliers.items()
    }
    reel = _column(source, header, body, REEL_SPEED_COLUMN) if REEL_SPEED_COLUMN in header else None
    return Trajectory(
        source, time, segments, positions, velocities, outputs, aerodynamics, multipliers, tensions, reel
    )
