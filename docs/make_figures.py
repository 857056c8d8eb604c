"""Regenerate the figures of docs/environment.md from the package's own kernels.

Run from the repository root: ``.venv/bin/python docs/make_figures.py``. Writes
``docs/figures/drag-law-angle.png`` (|D| of the two drag laws against the angle between tether
and apparent wind, evaluated through ``NoteLaw``/``CrossflowLaw.force_density``) and
``docs/figures/cd.png`` (what ``tetherdrag cd --plot`` draws by default).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tetherdrag_cli.figures.drag_coefficient import plot_correlations, plot_law_angles
from tetherdrag_cli.physics.drag_coefficient import AweboxPiecewise, White, correlation_curve

FIGURES = Path(__file__).resolve().parent / "figures"


def main() -> None:
    FIGURES.mkdir(exist_ok=True)
    plot_law_angles(
        FIGURES / "drag-law-angle.png", ct=0.05
    )  # ct of cases/crossflow-near-parallel-tether.toml
    reynolds = np.logspace(0.0, 7.0, 600)
    curves = [
        correlation_curve("awebox-piecewise (w = 0.1)", AweboxPiecewise(0.1), reynolds),
        correlation_curve("white", White(), reynolds),
    ]
    plot_correlations(curves, FIGURES / "cd.png")
    for name in ("drag-law-angle.png", "cd.png"):
        print(f"wrote {FIGURES / name}")


if __name__ == "__main__":
    main()
