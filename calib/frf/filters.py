"""Zero-phase anti-alias FIR filtering and decimation of sampled signals.

A data acquisition system samples fast and decimates: :func:`decimate` low-pass
filters with a linear-phase Kaiser-window FIR whose delay is removed, then
keeps every ``factor``-th sample; :func:`antialias_lowpass` is the same
filter without downsampling. Both are flat to about 1e-4 in the passband and
attenuate by at least 80 dB in the stopband.
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer, positive, real_samples

__all__ = ["antialias_lowpass", "decimate"]

_ATTENUATION_DB = 80.0


def _lowpass_taps(pass_edge: float, stop_edge: float) -> np.ndarray:
    """Odd-length Kaiser-window FIR low-pass; edges relative to the Nyquist frequency.

    Passband ripple and stopband attenuation both about 1e-4 (80 dB).
    """
    from scipy import signal as sps  # heavy: imported on first use

    numtaps, beta = sps.kaiserord(_ATTENUATION_DB, stop_edge - pass_edge)
    numtaps |= 1
    return sps.firwin(numtaps, 0.5 * (pass_edge + stop_edge), window=("kaiser", beta))


def decimate(x: np.ndarray, factor: int, *, axis: int = -1) -> np.ndarray:
    """Zero-phase anti-alias FIR low-pass, then keep every ``factor``-th sample.

    The filter (Kaiser window, linear phase with its delay removed) is flat
    to about 1e-4 up to 0.8 times the new Nyquist frequency and attenuates
    by at least 80 dB from the new Nyquist frequency up, so the usable band
    of the result is 0 .. 0.8 x (fs / factor) / 2; 0.8 .. 1 x the new
    Nyquist frequency is the transition band. Output sample m is at the time
    of input sample ``m factor``. The ends are filtered against zeros: discard
    about 25 output samples at each end (``(numtaps - 1) / (2 factor)`` with
    ``numtaps = 50 factor + 3``, e.g. 203 taps for a factor of 4).

    Parameters
    ----------
    x : array, shape (..., n, ...)
        Samples (finite).
    factor : int
        Decimation factor (>= 1; 1 returns a copy).
    axis : int
        Time axis.

    Returns
    -------
    array
        ``ceil(n / factor)`` samples along ``axis``, in the unit of ``x``,
        sampled at ``fs / factor``.
    """
    x = real_samples(x, "x")
    q = integer(factor, "factor", 1)
    if x.ndim == 0:
        raise CalibInputError("x: expected an array of samples")
    if q == 1:
        return x.copy()
    from scipy import signal as sps

    taps = _lowpass_taps(0.8 / q, 1.0 / q)
    return sps.resample_poly(x, 1, q, axis=axis, window=taps)


def antialias_lowpass(x: np.ndarray, fs: float, cutoff_hz: float, *, axis: int = -1) -> np.ndarray:
    """Zero-phase FIR low-pass: flat to ``cutoff_hz``, >= 80 dB down from 1.25 ``cutoff_hz``.

    The same Kaiser design as :func:`decimate` (passband ripple about 1e-4),
    without downsampling; apply it before decimating by hand or to band-limit
    a record. The ends are filtered against zeros: discard
    ``(numtaps - 1) / 2`` samples at each end (numtaps about
    ``20 fs / cutoff_hz``).

    Parameters
    ----------
    x : array
        Samples (finite).
    fs : float
        Sampling frequency [Hz].
    cutoff_hz : float
        Passband edge [Hz]; ``1.25 cutoff_hz < fs / 2``.
    axis : int
        Time axis.

    Returns
    -------
    array, same shape as x
        Filtered samples, in the unit of ``x``.
    """
    x = real_samples(x, "x")
    fs = positive(fs, "fs")
    cutoff = positive(cutoff_hz, "cutoff_hz")
    if x.ndim == 0:
        raise CalibInputError("x: expected an array of samples")
    if 1.25 * cutoff >= fs / 2:
        raise CalibInputError(
            f"cutoff_hz: expected below 0.8 fs / 2 = {0.4 * fs:g} Hz, got {cutoff:g}"
        )
    nyq = fs / 2
    taps = _lowpass_taps(cutoff / nyq, 1.25 * cutoff / nyq)
    half = (taps.size - 1) // 2
    from scipy import signal as sps

    y = sps.upfirdn(taps, x, up=1, down=1, axis=axis)
    return np.take(y, np.arange(half, half + x.shape[axis]), axis=axis)
