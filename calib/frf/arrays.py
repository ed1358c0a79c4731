"""Array helpers shared by the FRF modules: safe division, DFT line indices.

FRFs are NaN on lines where they are undefined (not excited, or a division
by ``j w`` at 0 Hz); these helpers produce that NaN without a floating-point
warning.
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError

__all__ = ["divide", "line_indices", "scatter_lines"]


def divide(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``num / den`` with NaN, and no warning, where ``den == 0``.

    Parameters
    ----------
    num, den : array_like
        Broadcastable numerator and denominator (real or complex, any unit).

    Returns
    -------
    array, broadcast shape
        Float or complex (``np.result_type(num, den, float)``), unit of
        ``num / den``.
    """
    num, den = np.asarray(num), np.asarray(den)
    shape = np.broadcast_shapes(num.shape, den.shape)
    out = np.full(shape, np.nan, dtype=np.result_type(num, den, float))
    np.divide(num, den, out=out, where=np.broadcast_to(den != 0, shape))
    return out


def line_indices(lines: object, n_freq: int) -> np.ndarray:
    """Validate DFT line indices into a grid of ``n_freq`` lines.

    Parameters
    ----------
    lines : array_like of int, shape (n_lines,)
        Non-empty, strictly increasing indices in ``0 .. n_freq - 1``.
    n_freq : int
        Number of lines of the grid.

    Returns
    -------
    array of int, shape (n_lines,)

    Raises
    ------
    CalibInputError
        ``"lines: expected ..."``.
    """
    idx = np.asarray(lines)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise CalibInputError("lines: expected a non-empty 1-D array of DFT line indices")
    if np.any(np.diff(idx) <= 0) or idx[0] < 0 or idx[-1] >= n_freq:
        raise CalibInputError(
            f"lines: expected increasing indices in 0 .. {n_freq - 1}, got {idx[0]} .. {idx[-1]}"
        )
    return idx.astype(int)


def scatter_lines(values: np.ndarray, idx: np.ndarray, n_freq: int) -> np.ndarray:
    """Values on some lines placed on the full grid, NaN elsewhere.

    Parameters
    ----------
    values : array, shape (..., n_lines)
        Values on the lines ``idx`` (any unit).
    idx : array of int, shape (n_lines,)
        Line indices into the grid.
    n_freq : int
        Number of lines of the grid.

    Returns
    -------
    array, shape (..., n_freq)
        Same dtype as ``values``.
    """
    out = np.full((*values.shape[:-1], n_freq), np.nan, dtype=values.dtype)
    out[..., idx] = values
    return out
