"""Figures of the studies (matplotlib, imported on use).

Every figure is drawn with matplotlib's own defaults and written by Agg, whatever the
environment holds (:func:`matplotlib_defaults`, called by each figure before it is made): a
``matplotlibrc`` (in the working directory, ``MATPLOTLIBRC``, ``MPLCONFIGDIR`` or
``~/.config/matplotlib``) is not used, so that a figure is the same on every machine and a
file's values cannot break it (``text.usetex: True`` without LaTeX, an empty
``axes.prop_cycle``, ``savefig.dpi: 1000000``, an unknown font); ``MPLBACKEND`` naming an
unknown backend is not read either.
"""

from __future__ import annotations

import logging
import os
import sys

#: The backend of every figure: they are written to files, never shown.
BACKEND = "agg"


def matplotlib_defaults() -> None:
    """Import matplotlib for files: the Agg backend and matplotlib's default style (see the module).

    ``MPLBACKEND`` is set aside while matplotlib is imported (it is validated then, and an
    unknown name raised) and put back. What matplotlib would log about the files it read and
    its configuration directory (a value it cannot parse, a directory it cannot write) is not
    shown unless its logger was configured: those files are not used. Each call restores the
    defaults, so every figure starts from the same style.
    """
    if "matplotlib" not in sys.modules:
        log = logging.getLogger("matplotlib")
        if log.level == logging.NOTSET:
            log.setLevel(logging.ERROR)
        saved = os.environ.pop("MPLBACKEND", None)
        try:
            import matplotlib
        finally:
            if saved is not None:
                os.environ["MPLBACKEND"] = saved
    import matplotlib

    matplotlib.use(BACKEND)
    matplotlib.rcdefaults()  # matplotlib's own style, not a matplotlibrc's (keeps the backend)


__all__ = ["BACKEND", "matplotlib_defaults"]
