"""Validation of the modal-analysis inputs: frequency grids, FRF matrices, poles, bands."""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError
from calib.validation import number

__all__ = ["band_mask", "frequencies", "frf_matrix", "frf_tensor", "pole_array"]


def frequencies(freq_hz: object, name: str = "freq_hz", *, positive: bool = True) -> np.ndarray:
    """A strictly increasing 1-D frequency grid.

    Parameters
    ----------
    freq_hz : array_like, shape (n_freq,)
        Frequencies [Hz], finite, >= 0.
    name : str
        Argument name for the error message.
    positive : bool
        Refuse 0 Hz too (the DC line) if True.

    Returns
    -------
    array of float, shape (n_freq,)
        [Hz].

    Raises
    ------
    CalibInputError
        ``"<name>: expected ..."``.
    """
    f = np.asarray(freq_hz)
    if np.iscomplexobj(f) or f.ndim != 1 or f.size == 0:
        raise CalibInputError(f"{name}: expected a non-empty 1-D array of real frequencies [Hz]")
    f = f.astype(float)
    if not np.all(np.isfinite(f)) or np.any(f < 0) or (positive and np.any(f == 0)):
        raise CalibInputError(
            f"{name}: expected finite frequencies > 0 Hz (drop the DC line), "
            f"got {f.min():g} .. {f.max():g}"
        )
    if np.any(np.diff(f) <= 0):
        raise CalibInputError(f"{name}: expected strictly increasing frequencies")
    return f


def frf_matrix(H: object, n_freq: int, name: str = "H") -> np.ndarray:
    """FRFs of one input to several outputs, finite, as a complex matrix.

    Parameters
    ----------
    H : array_like, shape (n_outputs, n_freq) or (n_freq,)
        FRFs (any form and unit).
    n_freq : int
        Number of frequency lines they must have.
    name : str
        Argument name for the error message.

    Returns
    -------
    complex array, shape (n_outputs, n_freq)

    Raises
    ------
    CalibInputError
        ``"<name>: expected shape ..."`` or ``"<name>: expected finite values ..."``.
    """
    arr = np.asarray(H)
    given = arr.shape
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n_freq or arr.shape[0] == 0:
        raise CalibInputError(
            f"{name}: expected shape (n_outputs, {n_freq}) to match freq_hz, got {given}"
        )
    try:
        arr = arr.astype(complex)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if not np.all(np.isfinite(arr)):
        raise CalibInputError(
            f"{name}: expected finite values; keep only the excited lines "
            "(e.g. FRFEstimate.lines) before modal analysis"
        )
    return arr


def pole_array(poles: object, name: str = "poles") -> np.ndarray:
    """Distinct stable poles, one per conjugate pair.

    Parameters
    ----------
    poles : array_like of complex, shape (n,)
        Poles ``s`` [rad/s] with ``Im(s) > 0`` and ``Re(s) <= 0``.
    name : str
        Argument name for the error message.

    Returns
    -------
    complex array, shape (n,)
        [rad/s].

    Raises
    ------
    CalibInputError
        ``"<name>: expected ..."``.
    """
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.ndim != 1:
        raise CalibInputError(f"{name}: expected a 1-D array of complex poles [rad/s]")
    if not np.all(np.isfinite(p)) or np.any(p.imag <= 0) or np.any(p.real > 0):
        raise CalibInputError(
            f"{name}: expected finite poles with Im(s) > 0 (one per conjugate pair) "
            "and Re(s) <= 0 (stable) [rad/s]"
        )
    if p.size > 1 and np.min(np.abs(p[:, None] - p[None, :]) + np.diag(np.full(p.size, 1.0))) == 0:
        raise CalibInputError(f"{name}: expected distinct poles")
    return p


def band_mask(f: np.ndarray, f_min: object, f_max: object) -> np.ndarray:
    """Lines of a frequency grid inside a band, at least 2 of them.

    Parameters
    ----------
    f : array, shape (n_freq,)
        Frequencies [Hz], increasing.
    f_min, f_max : float
        Band edges [Hz], ``0 < f_min < f_max``, inclusive.

    Returns
    -------
    array of bool, shape (n_freq,)
        True inside the band.

    Raises
    ------
    CalibInputError
        ``"f_min: ..."``, ``"f_max: ..."`` or ``"f_min, f_max: fewer than 2 ..."``.
    """
    lo = number(f_min, "f_min", gt=0.0)
    hi = number(f_max, "f_max", gt=lo)
    keep = (f >= lo) & (f <= hi)
    if np.count_nonzero(keep) < 2:
        raise CalibInputError(
            f"f_min, f_max: fewer than 2 frequency lines in {lo:g} .. {hi:g} Hz "
            f"(data cover {f[0]:g} .. {f[-1]:g} Hz)"
        )
    return keep


def frf_tensor(H: object, n_freq: int, name: str = "H") -> np.ndarray:
    """FRFs of one or several references to several outputs, finite, as a complex array.

    Parameters
    ----------
    H : array_like, shape (n_outputs, n_refs, n_freq), (n_outputs, n_freq) or (n_freq,)
        FRFs (any form and unit); the 2-D and 1-D forms are one reference.
    n_freq : int
        Number of frequency lines they must have.
    name : str
        Argument name for the error message.

    Returns
    -------
    complex array, shape (n_outputs, n_refs, n_freq)

    Raises
    ------
    CalibInputError
        As :func:`frf_matrix`.
    """
    arr = np.asarray(H)
    if arr.ndim != 3:
        return frf_matrix(arr, n_freq, name)[:, None, :]
    if arr.shape[2] != n_freq or 0 in arr.shape:
        raise CalibInputError(
            f"{name}: expected shape (n_outputs, n_refs, {n_freq}) to match freq_hz, "
            f"got {arr.shape}"
        )
    flat = frf_matrix(arr.reshape(-1, n_freq), n_freq, name)
    return flat.reshape(arr.shape)
