"""Figures of the studies (matplotlib, imported on use)."""

from __future__ import annotations

from typing import Any

from ..errors import printable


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
