"""Small vector operations on the last axis of arrays, for the hot loops of the numpy path."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a x b`` over the last axis (3 components), broadcast as numpy broadcasts.

    The same products and differences, in the same order, as ``numpy.cross`` (so the same bits),
    without its axis handling, which costs more than the product itself on the small arrays of
    one state (about 80 us a call against 15).

    Examples
    --------
    >>> cross(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])).tolist()
    [0.0, 0.0, 1.0]
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
