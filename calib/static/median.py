"""``numpy.median`` of a 1-D float array, bit for bit, without loading ``numpy.ma``.

numpy's median checks its NaN test for a masked array (``np.ma.isMaskedArray``),
which imports ``numpy.ma`` on the first call (about 15 ms of start-up, more
than the robust scales of a 10,000-posture fit take). The same partition, the
same mean of the middle one or two elements and the same NaN rule give the
same number.
"""

from __future__ import annotations

import numpy as np

__all__ = ["median"]


def median(x: np.ndarray) -> np.floating:
    """The median of ``x``, as ``np.median(x)`` computes it.

    Parameters
    ----------
    x : array, shape (n,)
        Values (float64; anything else goes to ``np.median`` itself).

    Returns
    -------
    numpy.float64
        The middle element, or the mean of the two middle elements; NaN when
        ``x`` holds a NaN.
    """
    a = np.asarray(x)
    if a.ndim != 1 or a.dtype != np.float64 or a.size == 0:
        return np.median(a)
    n = a.size
    half = n // 2
    kth = [half - 1, half] if n % 2 == 0 else [half]
    part = np.partition(a, [*kth, -1])  # the last element: a NaN sorts there
    middle = part[half : half + 1] if n % 2 else part[half - 1 : half + 1]
    result = np.mean(middle, axis=0)
    if np.isnan(part[-1]):
        return part[-1]
    return result
