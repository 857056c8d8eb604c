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
from typing import Any

from ..errors import printable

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


def as_plain_text(figure: Any) -> Any:
    """Every text of ``figure`` (titles, labels, legends; not the axes' numbers) shown as
    written; returns ``figure``.

    Called by every figure writer before the layout and the drawing: a case name or a
    description from a file is never read as mathtext (``$\\frac$`` in a name would end the
    drawing with a parse error), and its control characters are shown as their escapes
    (:func:`~tetherdrag_cli.errors.printable`; line breaks kept) instead of missing glyphs.
    """
    from matplotlib.axis import Axis, Tick
    from matplotlib.text import Text

    # The axes' own numbers (tick labels, offsets: 10^-3 in mathtext) are matplotlib's, not ours.
    numbers = {id(t) for tick in figure.findobj(Tick) for t in (tick.label1, tick.label2)}
    numbers.update(id(axis.offsetText) for axis in figure.findobj(Axis))
    for text in figure.findobj(Text):
        if id(text) in numbers:
            continue
        text.set_parse_math(False)
        content = text.get_text()
        if not content.isprintable():
            text.set_text(printable(content, newlines=True))
    return figure


__all__ = ["BACKEND", "as_plain_text", "matplotlib_defaults"]
