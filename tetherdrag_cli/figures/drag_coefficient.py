"""Figures of the drag coefficient against the Reynolds number, and of the drag laws' angle
dependence. Presentation only: the numbers come from :mod:`tetherdrag_cli.physics.drag_coefficient`
and :mod:`tetherdrag_cli.physics.elements`; matplotlib is imported when a figure is drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from ..physics.drag_coefficient import EXPERIMENTAL_DATA, CorrelationCurve
from ..physics.laws import CrossflowLaw, LocalFlow, NoteLaw
from . import as_plain_text, matplotlib_defaults

#: Reynolds numbers of tethers of airborne wind energy systems (physics notes: about 1e3 to 1e5).
TETHER_REYNOLDS = (1e3, 1e5)


def _pyplot() -> Any:
    matplotlib_defaults()  # files only, no display; matplotlib's own style
    import matplotlib.pyplot as plt

    return plt


def _split_runs(mask: NDArray[np.bool_]) -> list[slice]:
    """Slices of the maximal runs of equal values of ``mask``, overlapping by one point."""
    edges = np.flatnonzero(np.diff(mask.astype(int))) + 1
    bounds = [0, *edges.tolist(), len(mask)]
    return [slice(max(a - 1, 0), b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def plot_correlations(
    curves: Sequence[CorrelationCurve], path: str | Path | IO[bytes], title: str = "", fmt: str | None = None
) -> None:
    """Draw ``C_D`` against ``Re`` (log-log) for ``curves`` and write the figure to ``path``.

    Each curve is solid inside its range of validity and dotted outside it. The measured points
    a curve's source gives (``CorrelationCurve.data``) are drawn as markers labelled as data.
    The band of tether Reynolds numbers (``TETHER_REYNOLDS``) is shaded. The format follows the
    file's suffix (png, pdf, svg), or ``fmt`` when ``path`` is a binary file object.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.0, 5.0), dpi=150)
    ax.axvspan(*TETHER_REYNOLDS, color="0.93", zorder=0, label="typical tether Re")
    cd_min, cd_max = np.inf, 0.0
    for k, curve in enumerate(curves):
        color = f"C{k}"
        labelled = False
        for part in _split_runs(curve.in_range):
            inside = bool(curve.in_range[part.stop - 1])  # a run's first point may be the overlap
            ax.plot(
                curve.reynolds[part],
                curve.cd[part],
                color=color,
                linestyle="-" if inside else ":",
                linewidth=1.8 if inside else 1.2,
                label=curve.label if inside and not labelled else None,
            )
            labelled = labelled or inside
        if not labelled:
            ax.plot([], [], color=color, linestyle=":", label=f"{curve.label} (nowhere valid here)")
        if curve.nodes is not None:
            ax.plot(
                *curve.nodes, linestyle="none", marker=".", color=color, label=f"{curve.label}: its points"
            )
        finite = curve.cd[np.isfinite(curve.cd) & (curve.cd > 0)]
        if finite.size:
            cd_min, cd_max = min(cd_min, float(finite.min())), max(cd_max, float(finite.max()))
    shown = sorted({key for curve in curves for key in curve.data})
    markers = ("o", "s", "^", "D")
    for k, key in enumerate(shown):
        data = EXPERIMENTAL_DATA[key]
        ax.plot(
            data.reynolds,
            data.cd,
            linestyle="none",
            marker=markers[k % len(markers)],
            markersize=4,
            markerfacecolor="none",
            color="k",
            label=f"data: {data.label}",
        )
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_xscale("log")
    low = min(float(c.reynolds.min()) for c in curves)
    high = max(float(c.reynolds.max()) for c in curves)
    ax.set_xlim(low, high)
    if np.isfinite(cd_min) and cd_max > 5.0 * cd_min:  # a wide range: log axis, labels at 1-2-5
        ax.set_yscale("log")
        ax.set_ylim(max(cd_min / 1.5, 1e-2), min(cd_max * 1.5, 1e3))
        ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    elif np.isfinite(cd_min):  # a narrow one: linear
        pad = 0.1 * (cd_max - cd_min) + 0.02
        ax.set_ylim(max(cd_min - pad, 0.0), cd_max + pad)
    ax.set_xlabel("Reynolds number Re = rho |u_a| d / mu [-]")
    ax.set_ylabel("drag coefficient C_D [-]")
    ax.set_title(title or "Drag coefficient of a circular cylinder in cross-flow")
    if ax.get_yscale() == "log":
        ax.set_ylabel("drag coefficient C_D [-] (log scale)")
    ax.grid(True, which="major", color="0.8", linewidth=0.6)
    ax.grid(True, which="minor", color="0.9", linewidth=0.4)
    ax.plot([], [], color="0.3", linestyle=":", label="outside the range of validity")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    as_plain_text(fig).tight_layout()
    fig.savefig(path, format=fmt)
    plt.close(fig)


def law_angle_dependence(
    angles_deg: NDArray[np.float64], ct: float = 0.0
) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Drag of a tether at rest against the angle ``theta`` between it and a uniform wind.

    Evaluated through the laws' own kernels (:meth:`NoteLaw.force_density`,
    :meth:`CrossflowLaw.force_density`) with exact norms, in units of
    ``C_D (rho/2) d L |u_a|^2``.

    Returns
    -------
    dict
        Per law label, ``(along, across)``: the components of ``D`` along ``u_a`` and
        perpendicular to it [-], shape of ``angles_deg``.
    """
    theta = np.radians(np.asarray(angles_deg, dtype=float))
    apparent = np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], axis=-1)[None]  # tether along x
    speed_squared = np.ones(theta.shape)[None]
    axis = np.array([[1.0, 0.0, 0.0]])
    ones = np.ones(theta.shape)[None]
    two = 2.0 * ones  # rho = 2 and d = 1 make C_D rho d / 2 = 1
    laws: dict[str, Any] = {"note (eq. 10)": NoteLaw(), "crossflow": CrossflowLaw()}
    if ct > 0.0:
        laws[f"crossflow, ct = {ct:g}"] = CrossflowLaw(ct)
    out = {}
    for label, law in laws.items():
        flow = LocalFlow(apparent, speed_squared, axis, ones, two, np.ones((1, 1)), 0.0, 0.0)
        f = law.force_density(flow)[0]
        along = np.einsum("pk,pk->p", f, apparent[0])
        across = np.linalg.norm(f - along[:, None] * apparent[0], axis=-1)
        out[label] = (along, across)
    return out


def plot_law_angles(path: str | Path, ct: float = 0.05) -> None:
    """Figure of ``|D|`` (and its components) against the tether / apparent-wind angle.

    Left: ``|D|`` in units of ``C_D (rho/2) d L |u_a|^2`` for the note's law (``sin theta``),
    the cross-flow law (``sin^2 theta``) and the cross-flow law with a tangential coefficient
    ``ct`` (on ``pi d L``). Right: the component along the apparent wind (drag proper) and the
    one across it (a lift-like side force the cross-flow law produces and the note's does not).
    """
    plt = _pyplot()
    angles = np.linspace(0.0, 90.0, 181)
    curves = law_angle_dependence(angles, ct)
    fig, (left, right) = plt.subplots(1, 2, figsize=(10.0, 4.2), dpi=150)
    styles = ["-", "--", "-."]
    for k, (label, (along, across)) in enumerate(curves.items()):
        left.plot(angles, np.hypot(along, across), styles[k], color=f"C{k}", label=label)
        right.plot(angles, along, styles[k], color=f"C{k}", label=f"{label}: along u_a")
        if np.any(across > 1e-12):
            right.plot(
                angles,
                across,
                styles[k],
                color=f"C{k}",
                alpha=0.5,
                linewidth=1.0,
                label=f"{label}: across u_a",
            )
    left.set_title("|D| / (C_D (rho/2) d L |u_a|^2)")
    right.set_title("components along and across the apparent wind")
    for ax in (left, right):
        ax.set_xlabel("angle theta between tether and apparent wind [deg]")
        ax.set_xlim(0, 90)
        ax.set_xticks(range(0, 91, 15))
        ax.set_ylim(0, 1.05)
        ax.grid(True, color="0.85", linewidth=0.6)
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
