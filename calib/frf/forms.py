"""FRF forms: receptance, mobility and inertance, and the one conversion between them.

An FRF of a translation per force comes in three forms, the response being
a displacement, a velocity or an acceleration (thesis section 3.3.1
measures inertance with accelerometers; the vibrational decomposition,
eq. 3.3, works on receptances):

==============  ==============================  ======  =========================
form            response / force                p       unit
==============  ==============================  ======  =========================
``receptance``  displacement / force            0       [m/N]
``mobility``    velocity / force                1       [(m/s)/N]
``inertance``   acceleration / force            2       [(m/s^2)/N]
==============  ==============================  ======  =========================

(``inertance`` is also called accelerance.) With ``w = 2 pi f`` [rad/s]
they differ by powers of ``j w``: ``H_mobility = j w H_receptance``,
``H_inertance = (j w)^2 H_receptance = -w^2 H_receptance``, so
:func:`convert_frf` multiplies by ``(j w)^(p_to - p_from)``. Rotations per
moment convert the same way ([rad/(N m)], ...).
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError

__all__ = ["FRF_FORMS", "check_form", "convert_frf", "form_power"]

FRF_FORMS = ("receptance", "mobility", "inertance")
"""FRF forms, by increasing power ``p`` of ``j w`` (0, 1, 2)."""

_POWER = {form: p for p, form in enumerate(FRF_FORMS)}


def check_form(frf_form: object, name: str = "frf_form") -> str:
    """Validate an FRF form name.

    Parameters
    ----------
    frf_form : object
        One of :data:`FRF_FORMS`.
    name : str
        Argument name, the start of the error message.

    Returns
    -------
    str
        ``frf_form``.

    Raises
    ------
    CalibInputError
        ``"<name>: expected one of receptance, mobility, inertance, got ..."``.
    """
    if not isinstance(frf_form, str) or frf_form not in _POWER:
        raise CalibInputError(f"{name}: expected one of {', '.join(FRF_FORMS)}, got {frf_form!r}")
    return frf_form


def form_power(frf_form: str) -> int:
    """Power ``p`` of ``j w`` of an FRF form relative to the receptance.

    Parameters
    ----------
    frf_form : {"receptance", "mobility", "inertance"}
        The form.

    Returns
    -------
    int
        0, 1 or 2: ``H_form = (j w)^p H_receptance``.
    """
    return _POWER[check_form(frf_form)]


def _jw_power(w: np.ndarray, k: int) -> np.ndarray:
    """``(j w)^k`` for k = 0, 1, 2, complex, computed exactly (``-w^2`` for k = 2)."""
    if k == 0:
        return np.ones(w.shape, dtype=complex)
    if k == 1:
        return 1j * w
    return (-(w**2)).astype(complex)


def convert_frf(H: np.ndarray, freq_hz: np.ndarray, *, from_form: str, to_form: str) -> np.ndarray:
    """Convert FRFs between receptance, mobility and inertance.

    ``H_to = (j w)^(p_to - p_from) H_from`` with ``w = 2 pi freq_hz`` and
    p = 0, 1, 2 for receptance, mobility, inertance (module docstring), e.g.
    receptance ``= -H / w^2`` from inertance ``H``, mobility ``= H / (j w)``.

    Parameters
    ----------
    H : complex array, shape (..., n_freq)
        FRFs in ``from_form`` ([m/N], [(m/s)/N] or [(m/s^2)/N]); real arrays
        are accepted.
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz], finite (any order; 0 Hz allowed).
    from_form, to_form : {"receptance", "mobility", "inertance"}
        Forms of ``H`` and of the result.

    Returns
    -------
    complex array, shape (..., n_freq)
        ``H`` in ``to_form`` [m/N], [(m/s)/N] or [(m/s^2)/N] (a new array).
        Dividing by ``j w`` gives NaN, without a warning, at 0 Hz (e.g. the
        DC line of a receptance from an inertance); multiplying gives 0
        there.

    Raises
    ------
    CalibInputError
        On an unknown form, frequencies that are not a finite 1-D array, or
        ``H`` whose last axis does not match ``freq_hz``.
    """
    p = _POWER[check_form(to_form, "to_form")] - _POWER[check_form(from_form, "from_form")]
    arr = np.asarray(H)
    f = np.asarray(freq_hz, dtype=float)
    if f.ndim != 1 or not np.all(np.isfinite(f)):
        raise CalibInputError("freq_hz: expected a 1-D array of finite frequencies [Hz]")
    if arr.ndim == 0 or arr.shape[-1] != f.size:
        raise CalibInputError(
            f"H: expected the last axis to have one value per frequency ({f.size}), "
            f"got shape {arr.shape}"
        )
    w = 2.0 * np.pi * f
    if p == 0:
        return arr.astype(complex)
    if p > 0:
        return arr * _jw_power(w, p)
    # NaN where w = 0; the result keeps the memory layout of H, as a product does
    den = _jw_power(w, -p)
    out = np.full_like(arr, np.nan, dtype=np.result_type(arr, complex))
    np.divide(arr, den, out=out, where=den != 0)
    return out
