"""Figures of ``tetherdrag trajectory --plot-dir``: forces, errors, drag power and the orbit.

Every function takes one :class:`~tetherdrag_cli.studies.trajectory.SegmentAnalysis` and returns a
matplotlib ``Figure`` (no pyplot state), so tests can inspect it; :func:`write_figures` saves
them. matplotlib is imported inside the functions to keep the command line quick to start.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..io.awebox_csv import Trajectory
from ..io.outputs import Transaction, atomic_file
from ..studies.trajectory import ORBIT_QUANTITIES, SegmentAnalysis

#: Colours and line styles of the models, the same in every figure.
STYLE = {
    "reference": {"color": "black", "linestyle": "-", "linewidth": 2.0},
    "split": {"color": "tab:red", "linestyle": "-", "linewidth": 1.4},
    "single": {"color": "tab:orange", "linestyle": ":", "linewidth": 1.4},
    "multi": {"color": "tab:blue", "linestyle": "--", "linewidth": 1.4},
}
LABELS = {"upper": "upper node F_u", "lower": "lower node F_l", "total": "total drag D"}


def _figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _label(analysis: SegmentAnalysis, name: str) -> str:
    if name == "reference":
        return "reference"
    res = analysis.evaluation.models[name]
    return f"{name} (N_E = {res.n_elements}, rule '{res.rule}')"


def _title(analysis: SegmentAnalysis, what: str) -> str:
    s = analysis.segment
    return f"{what}\nsegment {s.name}: {s.kind} tether from node {s.parent} to node {s.node}, d = {s.diameter * 1e3:.3g} mm"


def forces_figure(trajectory: Trajectory, analysis: SegmentAnalysis) -> Any:
    """Magnitudes of the node forces over time, per model and for the reference [N]."""
    fig = _figure(9.0, 6.0)
    axes = fig.subplots(2, 1, sharex=True)
    ev = analysis.evaluation
    assert ev.reference_forces is not None
    for ax, side in zip(axes, ("upper", "lower"), strict=True):
        ax.plot(
            trajectory.time,
            np.linalg.norm(ev.reference_forces.get(side), axis=-1),
            label="reference",
            **STYLE["reference"],
        )
        for name, res in ev.models.items():
            ax.plot(
                trajectory.time,
                np.linalg.norm(res.forces.get(side), axis=-1),
                label=_label(analysis, name),
                **STYLE[name],
            )
        ax.set_ylabel(f"|{LABELS[side]}| [N]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle(_title(analysis, "Node forces"), fontsize=10)
    return fig


def errors_figure(trajectory: Trajectory, analysis: SegmentAnalysis) -> Any:
    """Normalised errors of the models against the reference over time, log scale [-]."""
    fig = _figure(9.0, 7.5)
    axes = fig.subplots(3, 1, sharex=True)
    ev = analysis.evaluation
    for ax, q in zip(axes, ORBIT_QUANTITIES, strict=True):
        for name, res in ev.models.items():
            if res.error is None or name == "single":  # 'single' equals 'split' (checked by validate)
                continue
            err = res.error[q]
            ax.semilogy(
                trajectory.time, np.where(err > 0, err, np.nan), label=_label(analysis, name), **STYLE[name]
            )
        ax.set_ylabel(f"error, {LABELS[q]}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(
        _title(analysis, "Errors against the reference (|x - x_ref| / |D_ref|; 'single' = 'split')"),
        fontsize=10,
    )
    return fig


def power_figure(trajectory: Trajectory, analysis: SegmentAnalysis) -> Any:
    """Power dissipated by the tether drag over time, with the cycle energy in the legend [W]."""
    fig = _figure(9.0, 4.5)
    ax = fig.subplots()
    for name in ("reference", *analysis.evaluation.models):
        if name == "single":
            continue
        energy = analysis.drag_energy[name]
        ax.plot(
            trajectory.time,
            analysis.drag_power[name] / 1e3,
            label=f"{_label(analysis, name)}: {energy / 1e3:.4g} kJ over the cycle",
            **STYLE[name],
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("drag power -(F_u . v_u + F_l . v_l) [kW]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(_title(analysis, "Tether drag power"), fontsize=10)
    return fig


def orbit_figure(
    trajectory: Trajectory, analysis: SegmentAnalysis, model: str = "multi", quantity: str = "upper"
) -> Any:
    """The upper node's path in 3D, coloured by the error of ``model`` at ``quantity`` [m]."""
    from matplotlib.colors import LogNorm

    fig = _figure(8.0, 6.5)
    ax = fig.add_subplot(projection="3d")
    q = trajectory.positions[analysis.segment.node]
    ql = trajectory.positions[analysis.segment.parent]
    res = analysis.evaluation.models[model]
    assert res.error is not None
    err = res.error[quantity]
    positive = err[err > 0]
    norm = LogNorm(vmin=float(positive.min()), vmax=float(positive.max())) if positive.size else None
    sc = ax.scatter(q[:, 0], q[:, 1], q[:, 2], c=err, cmap="viridis", norm=norm, s=10)
    for i in np.linspace(0, len(q) - 1, 6).astype(int)[:-1]:
        ax.plot(*zip(ql[i], q[i], strict=True), color="0.6", linewidth=0.8)
    ax.scatter(*ql[0], color="black", marker="^", s=40, label=f"node {analysis.segment.parent}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)
    bar = fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.1)
    bar.set_label(f"error of {_label(analysis, model)}, {LABELS[quantity]}")
    ax.set_title(
        _title(analysis, f"Path of node {analysis.segment.node}; grey: the tether at 5 instants"), fontsize=9
    )
    return fig


FIGURES = {"forces": forces_figure, "errors": errors_figure, "power": power_figure, "orbit": orbit_figure}


def figure_paths(names: list[str], directory: str | Path, fmt: str = "png") -> list[Path]:
    """The files :func:`write_figures` writes for segments named ``names``, in its order."""
    out = Path(directory)
    return [out / f"segment-{name}-{key}.{fmt}" for name in names for key in FIGURES]


def write_figures(
    trajectory: Trajectory,
    analyses: list[SegmentAnalysis],
    directory: str | Path,
    fmt: str = "png",
    transaction: Transaction | None = None,
) -> list[Path]:
    """Write every figure of every segment as ``DIR/segment-{name}-{figure}.{fmt}``.

    Each file is written atomically (:mod:`tetherdrag_cli.io.outputs`); with ``transaction``,
    they are renamed into place when it commits, else each at once.
    """
    written = []
    for analysis in analyses:
        for key, make in FIGURES.items():
            path = Path(directory) / f"segment-{analysis.segment.name}-{key}.{fmt}"
            figure = make(trajectory, analysis)
            if transaction is None:
                with atomic_file(path, "wb", "--plot-dir") as handle:
                    figure.savefig(handle, format=fmt, dpi=130)
            else:
                with transaction.file(path, "wb", "--plot-dir") as handle:
                    figure.savefig(handle, format=fmt, dpi=130)
            written.append(path)
    return written
