"""The HDF5 result file of ``tetherdrag trajectory --out``: per-instant results by segment.

The layout (``docs/hdf5-format.md``): the attributes ``tetherdrag_version``, ``export``,
``template``, ``command_line``; ``/time`` (T,) [s]; for every segment
``/segments/<id>`` (attributes ``node``, ``parent``, ``kind``, ``diameter`` [m]) with
``results/<model>/{total,moment,upper,lower}`` (T, 3) [N, N m] and ``error/<quantity>`` (T,),
``results/reference/{error_estimate,converged}``, with a sweep, ``sweep`` (:func:`write_sweep`) and,
for the main tether of a template with ``[tether]``, ``flexible`` (:func:`write_flexible`).

The analyses are those of :func:`tetherdrag_cli.studies.trajectory.analyse_trajectory` (read by
their attributes; this module imports nothing above io). The file is built in memory and written
through :mod:`tetherdrag_cli.io.outputs` in one piece, to a temporary file renamed into place.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Sequence
from typing import Any

import h5py
import numpy as np

from .. import __version__
from ..errors import printable
from ..physics.models import QUANTITIES
from .awebox_csv import Trajectory
from .outputs import Transaction


def write_sweep(group: Any, analysis: Any) -> None:
    """``/segments/<id>/sweep``: the N_E sweep and the N_E needed (nothing without a sweep).

    ``n_elements`` (K,); ``max_error/<quantity>`` (K,), the worst-instant error of 'multi';
    ``tolerances`` (T,); ``needed/<quantity>`` (T,) the answers, -1 where there is none, with
    ``needed/<quantity>_exact`` and ``_extrapolated`` (T,) flags; attribute ``predicted_cause``
    and ``predicted_order/<quantity>`` attributes of the ``max_error`` group.
    """
    if not analysis.sweep:
        return
    g = group.create_group("sweep")
    g.create_dataset("n_elements", data=np.asarray(analysis.sweep["n_elements"], dtype=np.int64))
    errors = g.create_group("max_error")
    for q, values in analysis.sweep["max_error"].items():
        errors.create_dataset(q, data=np.asarray(values, dtype=float))
    pred = analysis.sweep.get("predicted_order", {})
    g.attrs["predicted_cause"] = pred.get("cause", "")
    for q, v in pred.get("value", {}).items():
        errors.attrs[f"predicted_order_{q}"] = v
    tols = list(analysis.needed)
    g.create_dataset("tolerances", data=np.asarray(tols, dtype=float))
    needed = g.create_group("needed")
    for q in next(iter(analysis.needed.values()), {}):
        answers = [analysis.needed[t][q] for t in tols]
        needed.create_dataset(
            q, data=np.asarray([-1 if a.n_elements is None else a.n_elements for a in answers])
        )
        needed.create_dataset(f"{q}_exact", data=np.asarray([a.exact for a in answers]))
        needed.create_dataset(f"{q}_extrapolated", data=np.asarray([a.extrapolated for a in answers]))


#: ``/segments/<id>/flexible``'s per-instant datasets of shape (T,): dataset name, the
#: :class:`~tetherdrag_cli.physics.flexible.FlexibleResult` field (or the orbit's), unit.
FLEXIBLE_SCALARS = (
    ("tension_upper", "tension_upper", "N"),
    ("tension_lower", "tension_lower", "N"),
    ("length", "length", "m"),
    ("sag", "sag", "m"),
    ("straight_error_upper", "straight_error_upper", "1"),
    ("straight_error_lower", "straight_error_lower", "1"),
    ("drag_scale", "drag_scale", "N"),
    ("estimate", "estimate", "1"),
)
#: Its datasets of shape (T, 3) [N].
FLEXIBLE_VECTORS = ("upper", "lower", "upper_perp", "lower_perp", "straight_upper", "straight_lower")


def write_flexible(group: Any, orbit: Any) -> None:
    """``/segments/<id>/flexible``: the flexible tether at every instant (docs/hdf5-format.md).

    ``tension`` (T,) [N] the tension given at the upper node (from the export's multiplier);
    ``reel_speed`` (T,) [m/s]; the :data:`FLEXIBLE_SCALARS` and :data:`FLEXIBLE_VECTORS` of the
    shapes, NaN where a shape did not converge; ``straight_error`` (T,), the larger of the two
    nodes'; ``lumped_share`` (T,); ``converged`` (T,) bool and ``reason`` (T,) text (empty where
    converged). Attributes: ``tension_column``, ``tension_convention``, ``reel_speed_source``,
    ``tolerance``, ``template_not_used`` and ``unit`` on every dataset.
    """
    r = orbit.result
    g = group.create_group("flexible")
    g.attrs["tension_column"] = orbit.column
    g.attrs["tension_convention"] = "lambda |q_u - q_l| [N]"
    g.attrs["reel_speed_source"] = orbit.reel_speed_source
    g.attrs["tolerance"] = r.tolerance
    g.attrs["template_not_used"] = orbit.template_value

    def put(name: str, data: Any, unit: str) -> None:
        g.create_dataset(name, data=np.asarray(data), compression="gzip")
        g[name].attrs["unit"] = unit

    put("tension", orbit.tension, "N")
    put("reel_speed", orbit.reel_speed, "m/s")
    for name, attribute, unit in FLEXIBLE_SCALARS:
        put(name, getattr(r, attribute), unit)
    put("straight_error", r.straight_error, "1")
    put("lumped_share", orbit.lumped_share, "1")
    for name in FLEXIBLE_VECTORS:
        put(name, getattr(r, name), "N")
    g.create_dataset("converged", data=np.asarray(r.converged, dtype=bool))
    g.create_dataset("reason", data=[printable(x) for x in r.reason], dtype=h5py.string_dtype())


def trajectory_image(
    trajectory: Trajectory,
    template: str,
    analyses: Sequence[Any],
    command_line: str,
    flexible: Any = None,
) -> io.BytesIO:
    """The result file, built in memory (its size grows with the instants, not with N_E).

    Parameters
    ----------
    trajectory : Trajectory
        The export the analyses are of.
    template : str
        The template case file.
    analyses : sequence of SegmentAnalysis
        One per segment.
    command_line : str
        The command that wrote the file, stored as an attribute.
    flexible : FlexibleOrbit, optional
        The flexible main tether (:func:`tetherdrag_cli.studies.trajectory.analyse_flexible`),
        written into its segment's group.
    """
    image = io.BytesIO()
    with h5py.File(image, "w") as f:
        f.attrs["tetherdrag_version"] = __version__
        # File names and the command line may hold any bytes: stored as printable text.
        f.attrs["export"] = printable(trajectory.path)
        f.attrs["template"] = printable(template)
        f.attrs["command_line"] = printable(command_line)
        f.create_dataset("time", data=trajectory.time)
        for a in analyses:
            g = f.create_group(f"segments/{a.segment.name}")
            g.attrs.update({"node": a.segment.node, "parent": a.segment.parent, "kind": a.segment.kind})
            g.attrs["diameter"] = a.segment.diameter
            results = g.create_group("results")
            ev = a.evaluation
            groups = {
                name: (res.forces, res.error, res.n_elements, res.rule) for name, res in ev.models.items()
            }
            groups["reference"] = (ev.reference_forces, None, 0, ev.rule)
            for name, (forces, error, n, rule) in groups.items():
                m = results.create_group(name)
                m.attrs["rule"] = rule
                if name != "reference":
                    m.attrs["n_elements"] = n
                for q in ("total", "moment", "upper", "lower"):
                    m.create_dataset(q, data=forces.get(q), compression="gzip")
                if error is not None:
                    for q in QUANTITIES:
                        m.create_dataset(f"error/{q}", data=error[q], compression="gzip")
            results["reference"].create_dataset("error_estimate", data=ev.reference.error_estimate)
            results["reference"].create_dataset("converged", data=np.asarray(ev.reference.converged))
            write_sweep(g, a)
            if flexible is not None and flexible.segment.name == a.segment.name:
                write_flexible(g, flexible)
    return image


def write_trajectory_results(
    path: str | os.PathLike[str],
    trajectory: Trajectory,
    template: str,
    analyses: Sequence[Any],
    command_line: str,
    transaction: Transaction | None = None,
    option: str = "--out",
    flexible: Any = None,
) -> None:
    """Write the result file to ``path`` atomically (:mod:`tetherdrag_cli.io.outputs`).

    The file is built in memory by :func:`trajectory_image` and then written in one piece:
    HDF5 writing to a full disk itself crashes the process (SIGSEGV in h5py's clean-up), a plain
    write fails with ENOSPC, one line. With ``transaction``, the rename waits for it to commit.

    Raises
    ------
    InputError
        When the file cannot be written (a full disk included), naming ``option``. ``flexible`` as
    in :func:`trajectory_image`.
    """
    image = trajectory_image(trajectory, template, analyses, command_line, flexible)
    with contextlib.ExitStack() as stack:
        tx = transaction if transaction is not None else stack.enter_context(Transaction())
        with tx.file(path, "wb", option) as handle:
            handle.write(image.getbuffer())


__all__ = ["trajectory_image", "write_flexible", "write_sweep", "write_trajectory_results"]
