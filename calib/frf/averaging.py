"""Spectral averaging: periodic blocks, Welch segments, and H1/H2/Hv from the spectra.

Spectra are one-sided densities, ``G_xy(f_k) = (2 / (fs N_w)) E[conj(X_k) Y_k]``
for a block of DFT ``X`` with ``N_w = sum(w**2)`` (the ``scipy.signal.csd``
``scaling="density"`` convention; DC and Nyquist not doubled), in
``unit_x unit_y / Hz``. ``Gfy`` is force-to-response, so ``H1 = Gfy / Gff``.

Periodic excitation: each whole period after the transient is one
rectangular-window FFT block (:func:`periodic_blocks`), leakage-free on the
DFT lines ``k fs / period`` once the transient has decayed. Random
excitation: Welch averaging (:func:`welch_spectra`). Either way the spectra of
the responses come from one ``rfft`` of all blocks and channels (one more for
the force) and the sums over blocks from ``einsum`` (:func:`block_spectra`).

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
    "block_spectra",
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


def block_spectra(
    F: np.ndarray, Y: np.ndarray, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Averaged auto and cross spectra of force and responses from their block DFTs.

    Sums over blocks of every channel at once by ``einsum`` (no loop over
    channels, no temporaries the size of the blocks): the auto-spectra as
    ``mean(re^2 + im^2)``, the cross-spectra as ``E[conj(F) Y]``.

    Parameters
    ----------
    F : complex array, shape (n_blocks, n_freq)
        DFT of each (windowed) block of the force.
    Y : complex array, shape (n_outputs, n_blocks, n_freq)
        The same blocks of the responses.
    scale : array, shape (n_freq,)
        One-sided density factors (:func:`density_scale`) [1/Hz].

    Returns
    -------
    Gff : array, shape (n_freq,)
        [force^2/Hz].
    Gyy : array, shape (n_outputs, n_freq)
        [response^2/Hz].
    Gfy : complex array, shape (n_outputs, n_freq)
        ``E[conj(F) Y]`` [force response/Hz].
    """
    w = scale / F.shape[0]
    Gff = w * (np.einsum("bk,bk->k", F.real, F.real) + np.einsum("bk,bk->k", F.imag, F.imag))
    Gyy = w * (np.einsum("obk,obk->ok", Y.real, Y.real) + np.einsum("obk,obk->ok", Y.imag, Y.imag))
    Gfy = w * np.einsum("bk,obk->ok", F.conj(), Y)
    return Gff, Gyy, Gfy


def _window(window: str | tuple | np.ndarray, nperseg: int) -> np.ndarray:
    """Window samples: Hann in numpy (the default; no scipy.signal import), else scipy's."""
    if isinstance(window, np.ndarray):
        if window.size != nperseg:
            raise CalibInputError(
                f"window: expected {nperseg} samples (nperseg), got {window.size}"
            )
        return window
    if window in ("hann", ("hann",)):
        # scipy.signal.get_window("hann", n): the periodic (DFT-even) Hann window
        return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nperseg) / nperseg)
    from scipy import signal as sps  # heavy: only for the other windows

    try:
        return sps.get_window(window, nperseg)
    except ValueError as exc:
        raise CalibInputError(f"window: {exc}") from None


def _detrended(seg: np.ndarray, detrend: str | bool) -> np.ndarray:
    """Segments (..., nperseg) with their mean or least-squares line removed (a new array)."""
    if detrend == "constant":
        return seg - seg.mean(axis=-1, keepdims=True)
    if detrend == "linear":
        n = seg.shape[-1]
        t = np.arange(n) - (n - 1) / 2.0  # centred: the line's two terms are orthogonal
        slope = (seg @ t) / (t @ t)
        return seg - seg.mean(axis=-1, keepdims=True) - slope[..., None] * t
    return np.array(seg)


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

    The ``scipy.signal.welch``/``csd`` estimates (``scaling="density"``,
    ``average="mean"``, no padding), computed with one ``rfft`` of the
    segments of all responses at once (one of the force) and the sums over
    segments by ``einsum`` (:func:`block_spectra`); tests/test_spectral.py
    compares them with scipy's to 1e-12.

    Parameters
    ----------
    f : array, shape (n_samples,)
        Force samples [N].
    y : array, shape (n_outputs, n_samples)
        Response samples (e.g. [m/s^2]).
    fs : float
        Sampling frequency [Hz].
    window : str, tuple or array
        ``scipy.signal.get_window`` spec or ``nperseg`` samples.
    nperseg, noverlap : int
        Segment length and overlap [samples].
    detrend : {False, "constant", "linear"}
        Segment detrending (before the window, as scipy).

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
        ``"window: ..."`` when scipy refuses the window or it has the wrong length.
    """
    win = _window(window, nperseg)
    step = nperseg - noverlap
    n_seg = welch_segments(f.size, nperseg, noverlap)

    def blocks(x: np.ndarray) -> np.ndarray:
        seg = np.lib.stride_tricks.sliding_window_view(x, nperseg, axis=-1)
        seg = _detrended(seg[..., ::step, :][..., :n_seg, :], detrend)
        seg *= win
        return np.fft.rfft(seg, axis=-1)

    scale = density_scale(fs, nperseg, float(np.sum(win**2)))
    Gff, Gyy, Gfy = block_spectra(blocks(f), blocks(y), scale)
    return np.fft.rfftfreq(nperseg, 1.0 / fs), Gff, Gyy, Gfy
