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
from ..studies.trajectory import ORBIT_QUANTITIES, FlexibleOrbit, SegmentAnalysis
from . import as_plain_text, matplotlib_defaults

#: Colours and line styles of the models, the same in every figure.
STYLE = {
    "reference": {"color": "black", "linestyle": "-", "linewidth": 2.0},
    "split": {"color": "tab:red", "linestyle": "-", "linewidth": 1.4},
    "single": {"color": "tab:orange", "linestyle": ":", "linewidth": 1.4},
    "multi": {"color": "tab:blue", "linestyle": "--", "linewidth": 1.4},
}
LABELS = {"upper": "upper node F_u", "lower": "lower node F_l", "total": "total drag D"}


def _figure(width: float, height: float) -> Any:
    matplotlib_defaults()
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


def coinciding_models(analysis: SegmentAnalysis, rtol: float = 1e-12) -> list[tuple[str, ...]]:
    """The models in groups whose node forces agree at every instant (to ``rtol`` of |D_ref|).

    'split' and 'single' coincide by construction (one element, no moment arm): they are drawn
    once, with both names.
    """
    ev = analysis.evaluation
    assert ev.reference_forces is not None
    scale = float(np.max(np.linalg.norm(ev.reference_forces.total, axis=-1))) or 1.0
    groups: list[list[str]] = []
    for name, res in ev.models.items():
        for g in groups:
            other = ev.models[g[0]].forces
            if all(
                float(np.max(np.abs(res.forces.get(side) - other.get(side)))) <= rtol * scale
                for side in ("upper", "lower")
            ):
                g.append(name)
                break
        else:
            groups.append([name])
    return [tuple(g) for g in groups]


def sweep_figure(trajectory: Trajectory, analysis: SegmentAnalysis) -> Any:
    """Worst-instant error of 'multi' against N_E, per quantity, with the N_E needed marked.

    One line per quantity (distinct colours, markers and line styles), a horizontal line per
    tolerance, and at each tolerance a marker at the N_E needed (open where it lies beyond the
    sweep, found by the error model and evaluated there).
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter

    fig = _figure(7.5, 4.2)
    ax = fig.subplots()
    sweep = analysis.sweep
    ns = np.asarray(sweep["n_elements"], dtype=float)
    errors: dict[str, list[float]] = sweep["max_error"]  # type: ignore[assignment]
    styles = {
        "total": ("#1f77b4", "o", "-"),
        "upper": ("#d62728", "s", "--"),
        "lower": ("#2ca02c", "^", "-."),
        "moment": ("#9467bd", "D", ":"),
        "all": ("0.2", "", "-"),
    }
    shown = [q for q in ("total", "upper", "lower", "moment") if q in errors]
    for k, q in enumerate(shown):
        colour, marker, ls = styles[q]
        e = np.asarray(errors[q], dtype=float)
        offset = 1.0 + 0.025 * (k - 1.5)  # markers apart where the curves coincide
        ax.plot(
            ns * offset,
            np.where(e > 0, e, np.nan),
            color=colour,
            marker=marker,
            ls=ls,
            ms=4,
            lw=1.1,
            label=LABELS.get(q, "moment tau"),
            gid=f"sweep:{q}",
        )
    tops = []
    for tol, row in analysis.needed.items():
        ax.axhline(tol, color="0.55", lw=0.8, ls=(0, (1, 2)), gid=f"tolerance:{tol:g}")
        for name, ans in row.items():
            if ans.n_elements is None or name not in styles:
                continue
            colour, marker, _ = styles[name]
            ax.plot(
                [ans.n_elements],
                [tol],
                ls="none",
                marker=marker or "*",
                ms=7 if marker else 9,
                mfc=colour if not ans.extrapolated else "white",
                mec=colour,
                zorder=5,
                gid=f"needed:{name}:{tol:g}",
            )
            tops.append(ans.n_elements)
        ax.annotate(
            f"tolerance {tol:g}",
            (0.0, tol),
            xycoords=("axes fraction", "data"),
            xytext=(3, 2),
            textcoords="offset points",
            ha="left",
            fontsize=7,
            color="0.4",
        )
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    right = max([ns[-1], *tops])
    ax.set_xlim(ns[0] / 1.3, right * 1.3)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:.0f}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    values = np.concatenate(
        [np.asarray(errors[q], dtype=float) for q in shown] + [np.asarray(list(analysis.needed))]
    )
    values = values[np.isfinite(values) & (values > 0)]
    if values.size:
        ax.set_ylim(values.min() / 3.0, values.max() * 3.0)
    ax.set_xlabel("number of elements N_E")
    ax.set_ylabel("largest error over the orbit [-]")
    ax.grid(True, which="major", color="0.88", lw=0.6)
    pred: dict[str, Any] = sweep.get("predicted_order", {})  # type: ignore[assignment]
    if pred:
        ax.plot([], [], ls="none", label=f"predicted order {min(pred['value'].values()):.3g}")
    if any("all" in row for row in analysis.needed.values()):
        ax.plot(
            [], [], ls="none", marker="*", ms=9, mfc="0.2", mec="0.2", label="N_E needed, worst of the four"
        )
    ax.plot([], [], ls="none", marker="o", mfc="0.3", mec="0.3", label="N_E needed (open: beyond the sweep)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, borderaxespad=0.0)
    ax.set_title(
        _title(analysis, "N_E needed: worst instant of the orbit against N_E"), fontsize=9, loc="left"
    )
    return fig


def forces_figure(trajectory: Trajectory, analysis: SegmentAnalysis) -> Any:
    """Magnitudes of the node forces over time, per model and for the reference [N]."""
    fig = _figure(9.0, 6.0)
    axes = fig.subplots(2, 1, sharex=True)
    ev = analysis.evaluation
    assert ev.reference_forces is not None
    groups = coinciding_models(analysis)
    for ax, side in zip(axes, ("upper", "lower"), strict=True):
        ax.plot(
            trajectory.time,
            np.linalg.norm(ev.reference_forces.get(side), axis=-1),
            label="reference",
            **STYLE["reference"],
        )
        for names in groups:
            res = ev.models[names[0]]
            ax.plot(
                trajectory.time,
                np.linalg.norm(res.forces.get(side), axis=-1),
                label=" = ".join(_label(analysis, name) for name in names),
                gid="model:" + "=".join(names),
                **STYLE[names[0]],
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


def _shade_reel_in(ax: Any, time: Any, reel_speed: Any) -> None:
    """Shade the reel-in intervals (``dl_t < 0``) of a time axis, light grey."""
    reel_in = np.asarray(reel_speed) < 0.0
    start = None
    for i, flag in enumerate(reel_in):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(reel_in) - 1):
            end = i if flag else i - 1
            ax.axvspan(time[start], time[end], color="0.92", lw=0, zorder=0)
            start = None


def flexible_figure(trajectory: Trajectory, orbit: FlexibleOrbit, width: float = 7.0) -> Any:
    """The flexible main tether over the cycle: its straight-segment error at both nodes (log
    scale, the largest marked) above, the tension at both ends and the sag below; reel-in shaded,
    instants that did not converge marked on the time axis. ``width`` [inch]."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    small = width < 5.0
    font = 6 if small else 7
    fig = _figure(width, width * (0.95 if small else 0.78))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    time, r = trajectory.time, orbit.result
    for ax in (top, bottom):
        _shade_reel_in(ax, time, orbit.reel_speed)
        ax.grid(True, which="major", color="0.85", lw=0.5)
    styles = {"upper": ("tab:red", "-", "upper node"), "lower": ("tab:blue", "--", "lower node")}
    for q, (colour, ls, label) in styles.items():
        e = orbit.errors(q)
        top.semilogy(
            time, np.where(e > 0, e, np.nan), color=colour, ls=ls, lw=1.3, label=label, gid=f"error:{q}"
        )
    # Labels at 1, 2 and 5 of each decade where the errors span less than two, else at each decade.
    shown = np.concatenate([orbit.errors(q) for q in styles])
    shown = shown[np.isfinite(shown) & (shown > 0)]
    narrow = shown.size > 0 and shown.max() < 100.0 * shown.min()
    top.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0) if narrow else (1.0,)))
    top.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:.0e}"))
    top.yaxis.set_minor_formatter(NullFormatter())
    worst = orbit.extremes["max"]
    if np.isfinite(worst.max):
        top.plot([worst.time_of_max], [worst.max], "ko", ms=4, gid="largest")
        right = worst.time_of_max > 0.5 * (time[0] + time[-1])
        top.annotate(
            f"largest {worst.max:.2e}\nt = {worst.time_of_max:.3g} s, {worst.phase}",
            (worst.time_of_max, worst.max),
            xytext=(-6 if right else 6, -6),
            textcoords="offset points",
            fontsize=font,
            ha="right" if right else "left",
            va="top",
            bbox={"fc": "white", "ec": "none", "alpha": 0.75, "pad": 1.0},
        )
    missed = ~orbit.converged
    if missed.any():
        top.plot(
            time[missed],
            np.full(int(missed.sum()), top.get_ylim()[0]),
            "x",
            color="0.3",
            ms=5,
            clip_on=False,
            label="not converged",
            gid="not-converged",
        )
    top.set_ylabel("straight-segment error [-]", fontsize=font + 1)
    top.plot([], [], color="0.88", lw=6, label="reel-in")
    top.legend(
        fontsize=font, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4, frameon=False, borderaxespad=0.2
    )
    bottom.plot(
        time, orbit.tension / 1e3, color="black", lw=1.3, label="tension, upper (export)", gid="tension"
    )
    bottom.plot(time, r.tension_lower / 1e3, color="0.5", ls=":", lw=1.2, label="lower", gid="tension-lower")
    bottom.set_ylabel("tension [kN]", fontsize=font + 1)
    bottom.set_xlabel("time [s]", fontsize=font + 1)
    sag_axis = bottom.twinx()
    sag_axis.plot(time, r.sag, color="tab:green", ls="-.", lw=1.0, label="sag", gid="sag")
    sag_axis.set_ylabel("sag [m]", color="tab:green", fontsize=font + 1)
    sag_axis.tick_params(axis="y", colors="tab:green")
    lines = bottom.get_lines() + sag_axis.get_lines()
    bottom.legend(
        lines,
        [ln.get_label() for ln in lines],
        fontsize=font,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.0),
        ncol=3,
        frameon=False,
        borderaxespad=0.2,
    )
    for ax in (top, bottom, sag_axis):
        ax.tick_params(labelsize=font)
    s = orbit.segment
    fig.suptitle(
        f"Flexible against straight tether: segment {s.name}, d = {s.diameter * 1e3:.3g} mm,\n"
        f"tension at the upper node from the export's {orbit.column}",
        fontsize=font + 1,
        x=0.02,
        ha="left",
    )
    return fig


FIGURES = {"forces": forces_figure, "errors": errors_figure, "power": power_figure, "orbit": orbit_figure}
#: Drawn only when the analysis holds a sweep.
SWEEP_FIGURES = {"sweep": sweep_figure}


def figure_paths(
    names: list[str],
    directory: str | Path,
    fmt: str = "png",
    sweep: bool = False,
    flexible: str | None = None,
) -> list[Path]:
    """The files :func:`write_figures` writes for segments named ``names`` (with the sweep's
    figures when ``sweep``, and ``segment-{flexible}-flexible`` for the segment named
    ``flexible``), in its order."""
    out = Path(directory)
    keys = [*FIGURES, *(SWEEP_FIGURES if sweep else {})]
    paths = []
    for name in names:
        paths += [out / f"segment-{name}-{key}.{fmt}" for key in keys]
        if name == flexible:
            paths.append(out / f"segment-{name}-flexible.{fmt}")
    return paths


def write_figures(
    trajectory: Trajectory,
    analyses: list[SegmentAnalysis],
    directory: str | Path,
    fmt: str = "png",
    transaction: Transaction | None = None,
    flexible: FlexibleOrbit | None = None,
) -> list[Path]:
    """Write every figure of every segment as ``DIR/segment-{name}-{figure}.{fmt}``, and with
    ``flexible`` its segment's :func:`flexible_figure` as ``segment-{name}-flexible.{fmt}``.

    Each file is written atomically (:mod:`tetherdrag_cli.io.outputs`); with ``transaction``,
    they are renamed into place when it commits, else each at once.
    """
    written = []

    def save(path: Path, figure: Any) -> None:
        figure = as_plain_text(figure)
        if transaction is None:
            with atomic_file(path, "wb", "--plot-dir") as handle:
                figure.savefig(handle, format=fmt, dpi=130)
        else:
            with transaction.file(path, "wb", "--plot-dir") as handle:
                figure.savefig(handle, format=fmt, dpi=130)
        written.append(path)

    for analysis in analyses:
        figures = {**FIGURES, **(SWEEP_FIGURES if analysis.sweep else {})}
        for key, make in figures.items():
            save(Path(directory) / f"segment-{analysis.segment.name}-{key}.{fmt}", make(trajectory, analysis))
        if flexible is not None and flexible.segment.name == analysis.segment.name:
            save(
                Path(directory) / f"segment-{analysis.segment.name}-flexible.{fmt}",
                flexible_figure(trajectory, flexible),
            )
    return written
