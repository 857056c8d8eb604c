"""Figures of the studies (matplotlib, imported on use).

Every figure is drawn with matplotlib's own defaults and written by Agg, whatever the
environment holds (:func:`matplotlib_defaults`, called by each figure before it is made): a
``matplotlibrc`` (in the working directory, ``MATPLOTLIBRC``, ``MPLCONFIGDIR`` or
``~/.config/matplotlib``) is not read, so that a figure is the same on every machine and a
file cannot break it (``text.usetex: True`` without LaTeX, an empty ``axes.prop_cycle``,
``savefig.dpi: 1000000``, an unknown font) or hang it (a FIFO, ``/dev/zero``); ``MPLBACKEND``
naming an unknown backend is not read either.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import sys

#: The backend of every figure: they are written to files, never shown.
BACKEND = "agg"


def matplotlib_defaults() -> None:
    """Import matplotlib for files: the Agg backend and matplotlib's default style (see the module).

    matplotlib reads its ``matplotlibrc`` when imported, the first it finds of the working
    directory's, ``MATPLOTLIBRC``'s, the configuration directory's and its own: it is imported
    from its own data directory, so that its own is the first (the working directory is put
    back at once), with ``MPLBACKEND`` set aside (it is validated then, and an unknown name
    raised) and put back. What matplotlib logs about its configuration directory (one it
    cannot write) is not shown unless its logger was configured. Each call restores the
    defaults, so that every figure starts from the same style.
    """
    if "matplotlib" not in sys.modules:
        log = logging.getLogger("matplotlib")
        if log.level == logging.NOTSET:
            log.setLevel(logging.ERROR)
        saved = os.environ.pop("MPLBACKEND", None)
        here = os.open(".", os.O_RDONLY)  # the working directory, even if it was removed
        try:
            spec = importlib.util.find_spec("matplotlib")
            if spec is not None and spec.submodule_search_locations:
                os.chdir(os.path.join(next(iter(spec.submodule_search_locations)), "mpl-data"))
            import matplotlib  # noqa: F401 - reads mpl-data/matplotlibrc, its own defaults
        finally:
            os.fchdir(here)
            os.close(here)
            if saved is not None:
                os.environ["MPLBACKEND"] = saved
    import matplotlib

    matplotlib.use(BACKEND)
    matplotlib.rcdefaults()  # matplotlib's own style (the backend stays)


__all__ = ["BACKEND", "matplotlib_defaults"]
