"""The HDF5 result file of ``tetherdrag trajectory --out``: per-instant results by segment.

The layout (``docs/hdf5-format.md``): the attributes ``tetherdrag_version``, ``export``,
``template``, ``command_line``; ``/time`` (T,) [s]; for every segment
``/segments/<id>`` (attributes ``node``, ``parent``, ``kind``, ``diameter`` [m]) with
``results/<model>/{total,moment,upper,lower}`` (T, 3) [N, N m] and ``error/<quantity>`` (T,),
``results/reference/{error_estimate,converged}`` and, with a sweep, ``sweep`` (:func:`write_sweep`).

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


def trajectory_image(
    trajectory: Trajectory, template: str, analyses: Sequence[Any], command_line: str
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
    return image


def write_trajectory_results(
    path: str | os.PathLike[str],
    trajectory: Trajectory,
    template: str,
    analyses: Sequence[Any],
    command_line: str,
    transaction: Transaction | None = None,
    option: str = "--out",
) -> None:
    """Write the result file to ``path`` atomically (:mod:`tetherdrag_cli.io.outputs`).

    The file is built in memory by :func:`trajectory_image` and then written in one piece:
    HDF5 writing to a full disk itself crashes the process (SIGSEGV in h5py's clean-up), a plain
    write fails with ENOSPC, one line. With ``transaction``, the rename waits for it to commit.

    Raises
    ------
    InputError
        When the file cannot be written (a full disk included), naming ``option``.
    """
    image = trajectory_image(trajectory, template, analyses, command_line)
    with contextlib.ExitStack() as stack:
        tx = transaction if transaction is not None else stack.enter_context(Transaction())
        with tx.file(path, "wb", option) as handle:
            handle.write(image.getbuffer())


__all__ = ["trajectory_image", "write_sweep", "write_trajectory_results"]
