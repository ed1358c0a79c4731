"""Spectral averaging: periodic blocks, Welch segments, and H1/H2/Hv from the spectra.

Spectra are one-sided densities, ``G_xy(f_k) = (2 / (fs N_w)) E[conj(X_k) Y_k]``
for a block of DFT ``X`` with ``N_w = sum(w**2)`` (the ``scipy.signal.csd``
``scaling="density"`` convention; DC and Nyquist not doubled), in
``unit_x unit_y / Hz``. ``Gfy`` is force-to-response, so ``H1 = Gfy / Gff``.

Periodic excitation: each whole period after the transient is one
rectangular-window FFT block (:func:`periodic_blocks`), leakage-free on the
DFT lines ``k fs / period`` once the transient has decayed. Random
excitation: Welch averaging (:func:`welch_spectra`).

Bias of random excitation (Welch) on lightly damped structures: the window
smooths the spectra over its resolution bandwidth ``B_e`` (Hann: 1.5 fs /
nperseg), and a segment shorter than the impulse response leaks. At a
resonance of half-power bandwidth ``B_r = 2 zeta f_n = sigma / pi`` [Hz] the
peak is underestimated (the normalized bias of a spectral peak is about
``-(B_e / B_r)^2 / 3`` for ``B_e << B_r``, Bendat and Piersol) and the
coherence drops there even without noise. ``scipy.signal.csd``'s defaults
(Hann, 256 samples) are far too coarse for robot structures sampled at a few
hundred Hz: at fs = 256 Hz, a 4.8 Hz mode with 2 % damping (B_r = 0.19 Hz)
seen with 256-sample segments shows 0.19 of its true peak. Choose
``nperseg`` so that ``fs / nperseg`` is at most about a fifth of the
narrowest ``2 zeta f_n`` (bias about 3 % with Hann), with enough record for
the averages, or use periodic excitation, which has no such bias.
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError

from .arrays import divide, line_indices

__all__ = [
    "ESTIMATORS",
    "EXCITED_REL_POWER",
    "default_nperseg",
    "density_scale",
    "excited_lines",
    "frf_from_spectra",
    "periodic_blocks",
    "welch_segments",
    "welch_spectra",
]

ESTIMATORS = ("H1", "H2", "Hv")
"""Single-record estimator names accepted by :func:`calib.frf.estimate.estimate_frf`."""

EXCITED_REL_POWER = 1e-8
"""A DFT line counts as excited when its force auto-spectrum exceeds this
fraction of the largest one (-80 dB), unless the lines are given."""


def density_scale(fs: float, n: int, window_power: float) -> np.ndarray:
    """One-sided density factors for the ``n // 2 + 1`` lines of an n-sample block.

    Parameters
    ----------
    fs : float
        Sampling frequency [Hz].
    n : int
        Block length [samples].
    window_power : float
        ``sum(w**2)`` of the window (``n`` for a rectangular window).

    Returns
    -------
    array, shape (n // 2 + 1,)
        ``2 / (fs N_w)`` [1/Hz], halved at DC and (even ``n``) at Nyquist.
    """
    scale = np.full(n // 2 + 1, 2.0 / (fs * window_power))
    scale[0] /= 2.0
    if n % 2 == 0:
        scale[-1] /= 2.0
    return scale


def frf_from_spectra(
    Gff: np.ndarray, Gyy: np.ndarray, Gfy: np.ndarray, estimator: str
) -> tuple[np.ndarray, np.ndarray]:
    """H and ordinary coherence from auto and cross spectra.

    Parameters
    ----------
    Gff : array, shape (..., n_freq)
        Force auto-spectrum [force^2/Hz].
    Gyy : array, shape (n_outputs, n_freq)
        Response auto-spectra [response^2/Hz].
    Gfy : complex array, shape (n_outputs, n_freq)
        Cross spectra ``E[conj(F) Y]`` [force response/Hz].
    estimator : {"H1", "H2", "Hv"}
        ``H1 = Gfy / Gff``, ``H2 = Gyy / Gyf``, or ``Hv`` (total least
        squares; see :func:`calib.frf.estimate.estimate_frf`).

    Returns
    -------
    H : complex array, shape (n_outputs, n_freq)
        FRF [response unit / force unit]; NaN where a denominator is 0.
    coherence : array, shape (n_outputs, n_freq)
        ``|Gfy|^2 / (Gff Gyy)``, dimensionless.
    """
    coherence = divide(np.abs(Gfy) ** 2, Gff * Gyy).real
    if estimator == "H1":
        H = divide(Gfy, Gff)
    elif estimator == "H2":
        H = divide(Gyy, np.conj(Gfy))
    else:
        # Hv: the eigenvector (total least squares) solution for one input,
        # H = (Gyy - Gff + sqrt((Gff - Gyy)^2 + 4 |Gfy|^2)) / (2 Gyf), written
        # without cancellation: for a = Gyy - Gff < 0, (a + r) / (2 Gyf) equals
        # 2 Gfy / (r - a) since (a + r)(r - a) = 4 |Gfy|^2.
        a = Gyy - Gff
        r = np.hypot(a, 2.0 * np.abs(Gfy))
        H = np.where(a >= 0, divide(a + r, 2.0 * np.conj(Gfy)), divide(2.0 * Gfy, r - a))
    return H, coherence


def periodic_blocks(x: np.ndarray, period: int, skip: int, name: str) -> np.ndarray:
    """DFTs of the whole periods of ``x`` after the first ``skip``.

    Parameters
    ----------
    x : array, shape (..., n_samples)
        Samples (any unit).
    period : int
        Samples per period.
    skip : int
        Leading periods to drop (transient); a trailing partial period is
        ignored.
    name : str
        Name of ``x`` for the error message.

    Returns
    -------
    complex array, shape x.shape[:-1] + (n_blocks, period // 2 + 1)
        Unscaled ``rfft`` of each period [unit of x].

    Raises
    ------
    CalibInputError
        ``"skip_periods: ..."`` when no whole period is left.
    """
    n_blocks = x.shape[-1] // period - skip
    if n_blocks < 1:
        raise CalibInputError(
            f"skip_periods: {x.shape[-1]} samples of {name} hold "
            f"{x.shape[-1] // period} whole periods of {period}; after skipping {skip} "
            "none is left"
        )
    seg = x[..., skip * period : (skip + n_blocks) * period]
    return np.fft.rfft(seg.reshape(*x.shape[:-1], n_blocks, period), axis=-1)


def excited_lines(Gff: np.ndarray, lines: object, n_freq: int) -> np.ndarray:
    """The excited DFT lines: those given, or where the force has power.

    Parameters
    ----------
    Gff : array, shape (n_freq,)
        Force auto-spectrum [force^2/Hz].
    lines : array of int or None
        Given line indices (validated), or None: the lines with ``Gff``
        above :data:`EXCITED_REL_POWER` times its maximum.
    n_freq : int
        Number of lines.

    Returns
    -------
    array of int, shape (n_lines,)

    Raises
    ------
    CalibInputError
        On bad ``lines``, or ``"force: the force is zero on every DFT line"``.
    """
    if lines is not None:
        return line_indices(lines, n_freq)
    top = np.max(Gff)
    if top <= 0:
        raise CalibInputError("force: the force is zero on every DFT line")
    return np.flatnonzero(Gff > EXCITED_REL_POWER * top)


def welch_segments(n: int, nperseg: int, noverlap: int) -> int:
    """Number of Welch segments of ``nperseg`` samples overlapping by ``noverlap`` in ``n``.

    Parameters
    ----------
    n, nperseg, noverlap : int
        Record length, segment length and overlap [samples].

    Returns
    -------
    int
        0 if the record is shorter than one segment.
    """
    return 0 if n < nperseg else (n - noverlap) // (nperseg - noverlap)


def default_nperseg(n: int, overlap: float) -> int:
    """Largest power of two <= 2**14 giving at least 8 Welch segments.

    Parameters
    ----------
    n : int
        Record length [samples].
    overlap : float
        Overlap fraction, 0 <= overlap < 1.

    Returns
    -------
    int
        Segment length [samples], 16 .. 16384.

    Raises
    ------
    CalibInputError
        ``"response: <n> samples are too few ..."``.
    """
    for m in range(14, 3, -1):
        p = 2**m
        if welch_segments(n, p, round(overlap * p)) >= 8:
            return p
    raise CalibInputError(
        f"response: {n} samples are too few for 8 Welch segments of at least 16 samples; "
        "pass nperseg explicitly"
    )


def welch_spectra(
    f: np.ndarray,
    y: np.ndarray,
    fs: float,
    window: str | tuple | np.ndarray,
    nperseg: int,
    noverlap: int,
    detrend: str | bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Welch-averaged auto and cross spectra of one force and several responses.

    Parameters
    ----------
    f : array, shape (n_samples,)
        Force samples [N].
    y : array, shape (n_outputs, n_samples)
        Response samples (e.g. [m/s^2]).
    fs : float
        Sampling frequency [Hz].
    window : str, tuple or array
        ``scipy.signal.get_window`` spec or samples.
    nperseg, noverlap : int
        Segment length and overlap [samples].
    detrend : {False, "constant", "linear"}
        Segment detrending.

    Returns
    -------
    freq_hz : array, shape (nperseg // 2 + 1,)
        Frequencies [Hz].
    Gff : array, shape (n_freq,)
        [force^2/Hz].
    Gyy : array, shape (n_outputs, n_freq)
        [response^2/Hz].
    Gfy : complex array, shape (n_outputs, n_freq)
        ``E[conj(F) Y]`` [force response/Hz].

    Raises
    ------
    CalibInputError
        ``"window: ..."`` when scipy refuses the window.
    """
    from scipy import signal as sps  # heavy: only for random excitation

    kw = dict(fs=fs, nperseg=nperseg, noverlap=noverlap, detrend=detrend, scaling="density")
    try:
        freq, Gff = sps.welch(f, window=window, **kw)
        _, Gyy = sps.welch(y, window=window, axis=-1, **kw)
        _, Gfy = sps.csd(f[None, :], y, window=window, axis=-1, **kw)
    except ValueError as exc:
        raise CalibInputError(f"window: {exc}") from None
    return freq, Gff, Gyy, Gfy
