"""The figure of ``tetherdrag shape`` (matplotlib, imported on use; no pyplot global state).

:func:`shape_figure` draws the flexible tether in the chord's plane beside the straight chord:
along the chord from the lower node, and the distance from it towards the largest sag (the
part out of that plane is not drawn; the caption says how large it is). At each node, the parts
normal to the chord of the node forces in that plane, of the flexible tether and of the straight
segment, as arrows of one scale (the part along the chord is the straight model's free tension,
not comparable). With a tension sweep, a second panel: the straight-segment error of both nodes
against the tension on log-log axes, the tolerances as horizontal lines and the answers marked.

Every artist a test may look for carries a ``gid``: ``shape``, ``chord``, ``force:flexible:upper``
(and ``lower``, ``straight``), ``error:upper``, ``error:lower``, ``not-converged``,
``tolerance:<tol>``, ``threshold:<tol>``, ``case-tension``.
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING, Any

import numpy as np

from ..io.case import Case
from ..io.outputs import Transaction
from ..studies.flexible import (
    ABOVE,
    NOWHERE,
    WHOLE_RANGE,
    ShapeStudy,
    TensionSweep,
    chord_plane,
    tension_text,
    tolerance_text,
)
from . import matplotlib_defaults
from .convergence import COLUMN_WIDTH, WIDE_PANEL_WIDTH, save_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Default width of a panel [in].
PANEL_WIDTH = 7.0
#: Colours of the flexible tether and the straight segment; of the two nodes' errors.
FLEXIBLE, STRAIGHT = "#1f77b4", "#d62728"
NODE_STYLE = {"upper": ("#9467bd", "s", "-"), "lower": ("#2ca02c", "^", (0, (4, 2)))}
#: How a tolerance is drawn, and the mark of its answer.
TOLERANCE_LINE: dict[str, Any] = {"color": "0.5", "lw": 0.8, "ls": (0, (1, 2))}
ANSWER_MARK: dict[str, Any] = {"marker": "*", "mfc": "0.1", "mec": "0.1"}
#: The longest arrow, as a fraction of the panel's vertical span of the shape.
ARROW_FRACTION = 0.8


def _arrows(
    ax: Axes, study: ShapeStudy, plane: dict[str, Any], length: float, top: float
) -> tuple[float, list[Any]]:
    """The in-plane normal parts of both force pairs as vertical arrows at the nodes, one scale
    for all four; the scale [N per m of the vertical axis] and the legend handles."""
    from matplotlib.lines import Line2D

    shape = study.shape
    n = plane["n"]
    parts = {
        (kind, node): float(np.asarray(getattr(shape, f"{prefix}{node}")[0]) @ n)
        for kind, prefix in (("flexible", ""), ("straight", "straight_"))
        for node in ("upper", "lower")
    }
    largest = max(abs(v) for v in parts.values())
    if not (largest > 0.0 and math.isfinite(largest)):
        return math.nan, []
    metres = ARROW_FRACTION * top / largest
    offset = 0.012 * length
    for (kind, node), value in parts.items():
        x = (length if node == "upper" else 0.0) + (-offset if kind == "flexible" else offset)
        ax.annotate(
            "",
            xy=(x, value * metres),
            xytext=(x, 0.0),
            arrowprops={
                "arrowstyle": "-|>",
                "color": FLEXIBLE if kind == "flexible" else STRAIGHT,
                "lw": 1.6,
            },
            gid=f"force:{kind}:{node}",
            zorder=5,
        )
    handles = [
        Line2D(
            [], [], color=FLEXIBLE, lw=1.6, marker=">", ms=5, label="node force normal to the chord: flexible"
        ),
        Line2D(
            [], [], color=STRAIGHT, lw=1.6, marker=">", ms=5, label="node force normal to the chord: straight"
        ),
    ]
    return 1.0 / metres, handles


def _metres(distance: float, length: float) -> str:
    """A distance out of the plane: ``"up to 1.2 m"``, or ``"none"`` below round-off of the chord."""
    return "none" if distance <= 1e-9 * length else f"up to {distance:.2g} m"


def _shape_panel(ax: Axes, key: Axes, study: ShapeStudy, fs: int, wrap: int) -> None:
    """The shape in the chord's plane, the chord, the nodes and the force arrows; the legend in
    ``key``."""

    shape, states = study.shape, study.states
    length = float(states.length[0])
    ax.set_xlabel("along the chord from the lower node [m]", fontsize=fs + 1)
    ax.set_ylabel("distance from the chord [m]", fontsize=fs + 1)
    ax.tick_params(labelsize=fs)
    ax.grid(True, color="0.9", lw=0.5)
    key.axis("off")
    if not shape.converged[0]:
        ax.text(
            0.5,
            0.5,
            "the flexible shape did not converge: nothing to draw",
            ha="center",
            transform=ax.transAxes,
            fontsize=fs + 1,
        )
        return
    plane = chord_plane(states, shape)
    (line,) = ax.plot(
        plane["along"], plane["normal"], color=FLEXIBLE, lw=1.8, label="flexible tether", gid="shape"
    )
    (chord,) = ax.plot(
        [0.0, length],
        [0.0, 0.0],
        color="0.3",
        lw=1.0,
        ls=(0, (5, 3)),
        label="straight segment (the chord)",
        gid="chord",
    )
    ax.plot([0.0, length], [0.0, 0.0], ls="none", marker="o", color="0.15", ms=5, zorder=6)
    for x, name, align in ((0.0, "lower node", "left"), (length, "upper node", "right")):
        ax.annotate(
            name, (x, 0.0), xytext=(0, -11), textcoords="offset points", ha=align, fontsize=fs, color="0.2"
        )
    sag = float(shape.sag[0])
    top = max(float(np.max(plane["normal"])), sag, 1e-9)
    per_metre, handles = _arrows(ax, study, plane, length, top)
    ax.set_xlim(-0.05 * length, 1.05 * length)
    ax.set_ylim(-0.25 * top, 1.2 * top)
    out = float(np.max(np.abs(plane["out"])))
    caption = (
        f"sag {sag:.3g} m, L_t = {float(shape.length[0]):.5g} m, chord {length:.5g} m, "
        f"{tension_text(float(shape.tension_upper[0]))} at the upper node; the vertical axis is stretched. "
        f"Not drawn: the parts out of this plane (the shape's: {_metres(out, length)}; the forces')"
    )
    if math.isfinite(per_metre):
        caption += f"; arrows: 1 m of the vertical axis = {per_metre:.3g} N"
    ax.set_title(textwrap.fill(caption, wrap), fontsize=fs, loc="left", color="0.25")
    key.legend(
        handles=[line, chord, *handles], fontsize=fs, loc="upper left", frameon=False, borderaxespad=0.0
    )


def _draw_thresholds(ax: Axes, sweep: TensionSweep, fs: int) -> list[Any]:
    """Each tolerance as a horizontal line, a star at its answer (or a note that it is met over
    the whole range, or nowhere); the legend handle."""
    from matplotlib.lines import Line2D

    handles: list[Any] = []
    for threshold in sweep.thresholds:
        ax.axhline(threshold.tolerance, **TOLERANCE_LINE, gid=f"tolerance:{threshold.tolerance:g}")
        if threshold.status == ABOVE:
            ax.plot(
                [threshold.tension],
                [threshold.tolerance],
                ls="none",
                **ANSWER_MARK,
                ms=9,
                zorder=6,
                gid=f"threshold:{threshold.tolerance:g}",
            )
            ax.annotate(
                tension_text(threshold.tension),
                (threshold.tension, threshold.tolerance),
                xytext=(5, 4),
                textcoords="offset points",
                fontsize=fs,
                color="0.1",
            )
        elif threshold.status in (NOWHERE, WHOLE_RANGE):
            said = "not met in the range" if threshold.status == NOWHERE else "met over the whole range"
            ax.annotate(
                f"{tolerance_text(threshold.tolerance)}: {said}",
                (0.0, threshold.tolerance),  # on the left, where a falling error is far from it
                xycoords=("axes fraction", "data"),
                xytext=(3, 3),
                textcoords="offset points",
                ha="left",
                fontsize=fs - 1,
                color="0.3",
            )
    if sweep.thresholds:
        label = "tolerance, and the tension above which it is met"
        handles.append(Line2D([], [], **TOLERANCE_LINE, **ANSWER_MARK, ms=8, label=label))
    return handles


def _sweep_panel(ax: Axes, key: Axes, study: ShapeStudy, sweep: TensionSweep, fs: int, wrap: int) -> None:
    """The straight-segment error of both nodes against the tension; tolerances and answers."""
    from matplotlib.transforms import blended_transform_factory

    handles: list[Any] = []
    t = sweep.tensions
    for node in ("upper", "lower"):
        colour, marker, style = NODE_STYLE[node]
        error = getattr(sweep, f"error_{node}")
        error = np.where(error > 0.0, error, np.nan)
        (line,) = ax.plot(
            t,
            error,
            color=colour,
            marker=marker,
            ms=3.5,
            ls=style,
            lw=1.0,
            label=f"{node} node",
            gid=f"error:{node}",
        )
        handles.append(line)
    if not sweep.converged.all():
        below = blended_transform_factory(ax.transData, ax.transAxes)
        (failed,) = ax.plot(
            t[~sweep.converged],
            np.full(int(np.count_nonzero(~sweep.converged)), 0.03),
            ls="none",
            marker="x",
            color="0.2",
            transform=below,
            gid="not-converged",
            label="did not converge (not used)",
        )
        handles.append(failed)
    handles += _draw_thresholds(ax, sweep, fs)
    shape = study.shape
    if shape.converged[0] and t[0] <= float(shape.tension_upper[0]) <= t[-1]:
        handles.append(
            ax.axvline(
                float(shape.tension_upper[0]),
                color="0.35",
                lw=0.9,
                ls="-.",
                gid="case-tension",
                label=f"the shape drawn ({tension_text(float(shape.tension_upper[0]))})",
            )
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tension at the upper node [N]", fontsize=fs + 1)
    ax.set_ylabel("straight-segment error [-]", fontsize=fs + 1)
    ax.tick_params(labelsize=fs)
    ax.grid(True, which="major", color="0.88", lw=0.5)
    ax.set_title(
        textwrap.fill("|P (F_flexible - F_straight)| / |D_ref| at each node, P normal to the chord", wrap),
        fontsize=fs,
        loc="left",
        color="0.25",
    )
    key.axis("off")
    key.legend(handles=handles, fontsize=fs, loc="upper left", frameon=False, borderaxespad=0.0)


def shape_figure(case: Case, study: ShapeStudy, width: float | None = None) -> Figure:
    """The figure of a shape study: the shape panel, and the sweep's panel when there is one.

    Parameters
    ----------
    case : Case
        The case (its name and description are the title).
    study : ShapeStudy
        The study.
    width : float, optional
        Width [in]; the panels stand side by side when each gets at least ``COLUMN_WIDTH``, else
        one above the other; smaller type below ``WIDE_PANEL_WIDTH`` a panel. Default
        :data:`PANEL_WIDTH` a panel.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot.
    """
    matplotlib_defaults()
    from matplotlib.figure import Figure

    panels = 1 if study.sweep is None else 2
    w = width if width is not None else PANEL_WIDTH * panels
    cols = panels if w / panels >= COLUMN_WIDTH - 1e-9 else 1
    rows = panels // cols
    panel_width = w / cols
    small = panel_width < WIDE_PANEL_WIDTH - 1e-9
    fs = 7 if small else 8
    wrap = max(30, int(panel_width * (13 if small else 12)))
    height = (4.1 if small else 4.4) * rows
    fig = Figure(figsize=(w, height), layout="constrained")
    grid = fig.add_gridspec(2 * rows, cols, height_ratios=[1.0, 0.32] * rows)
    title = f"{case.name}: {case.description}" if case.description else case.name
    fig.suptitle(textwrap.fill(title, int(w * 11)), x=0.01, ha="left", fontsize=fs + 1.5, fontweight="bold")
    cells = [(2 * (k // cols), k % cols) for k in range(panels)]
    r, c = cells[0]
    _shape_panel(fig.add_subplot(grid[r, c]), fig.add_subplot(grid[r + 1, c]), study, fs, wrap)
    if study.sweep is not None:
        r, c = cells[1]
        _sweep_panel(
            fig.add_subplot(grid[r, c]), fig.add_subplot(grid[r + 1, c]), study, study.sweep, fs, wrap
        )
    return fig


def save_shape_figure(
    case: Case,
    study: ShapeStudy,
    path: str,
    width: float | None = None,
    transaction: Transaction | None = None,
) -> None:
    """Draw :func:`shape_figure` and write it to ``path`` (PNG, SVG or PDF by the suffix)."""
    save_figure(shape_figure(case, study, width), path, transaction)
