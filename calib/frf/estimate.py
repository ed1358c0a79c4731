"""FRF estimation from shaker tests: H1/H2/Hv from one record, the FRFEstimate record.

Thesis section 3.3.1 measures inertance FRFs (acceleration over force) with
periodic random shaker excitation and ensemble averaging. This module turns
force and response time series, real or simulated, into those FRFs:

- :func:`estimate_frf`: one record. With ``period`` (periodic excitation,
  e.g. a multisine on the DFT grid of the period) the leading transient
  periods are dropped, each remaining whole period is one rectangular-window
  FFT block, and the spectra are averaged over blocks: once the transient
  has decayed this is leakage-free on the DFT lines ``k fs / period``.
  Without ``period`` (random excitation) it is Welch averaging.
- :func:`calib.frf.robust.estimate_frf_realizations`: several independent
  random-phase realizations of P periods each, with the noise and
  nonlinear-distortion variances of Pintelon and Schoukens' robust method.

The spectra conventions and the bias of Welch averaging on lightly damped
structures are in :mod:`calib.frf.averaging`; conversions between
inertance, mobility and receptance in :mod:`calib.frf.forms`; anti-alias
filtering and decimation in :mod:`calib.frf.filters`.

Random error (Bendat and Piersol): the normalized random error of ``|H1|``
is ``sqrt((1 - gamma^2) / (2 gamma^2 n_d))`` with ``gamma^2`` the ordinary
coherence and ``n_d`` the number of averages; the phase error in rad has the
same value (:meth:`FRFEstimate.random_error`).
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Real

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer, positive, real_samples

from .arrays import divide, line_indices, scatter_lines
from .averaging import (
    ESTIMATORS,
    block_spectra,
    default_nperseg,
    density_scale,
    excited_lines,
    frf_from_spectra,
    periodic_blocks,
    welch_segments,
    welch_spectra,
)

__all__ = ["ROBUST", "FRFEstimate", "estimate_frf"]

ROBUST = "robust"
"""Estimator name of a realization-averaged FRF (:mod:`calib.frf.robust`)."""


def _samples(x: object, name: str) -> np.ndarray:
    """:func:`calib.validation.real_samples` without its copy of float input (read only here)."""
    arr = np.asarray(x)
    if arr.dtype != np.float64:
        return real_samples(arr, name)
    if not np.all(np.isfinite(arr)):
        return real_samples(arr, name)  # names the NaN or inf samples
    return arr


def _signals(force, response) -> tuple[np.ndarray, np.ndarray]:
    """Validate one record: force (n,), response (n_outputs, n) or (n,)."""
    f = _samples(force, "force")
    y = _samples(response, "response")
    if f.ndim != 1:
        raise CalibInputError(f"force: expected shape (n_samples,), got {f.shape}")
    if y.ndim == 1:
        y = y[None, :]
    if y.ndim != 2 or y.shape[1] != f.size or y.shape[0] == 0:
        raise CalibInputError(
            f"response: expected shape (n_outputs, {f.size}) or ({f.size},) to match force, "
            f"got {np.shape(response)}"
        )
    return f, y


@dataclass(frozen=True, eq=False)
class FRFEstimate:
    """An estimated FRF matrix column (one force, several responses) with its spectra.

    Attributes
    ----------
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz].
    H : complex array, shape (n_outputs, n_freq)
        FRF, response unit per force unit (inertance: (m/s^2)/N); NaN on
        lines that were not excited (periodic excitation).
    coherence : array, shape (n_outputs, n_freq)
        Ordinary coherence ``|Gfy|^2 / (Gff Gyy)`` in [0, 1]; NaN where
        ``H`` is. Identically 1 with a single average.
    n_averages : int
        Number of averaged blocks (periods, or Welch segments; overlapping
        segments are not independent, so with overlap the effective number is
        somewhat smaller).
    estimator : str
        ``"H1"``, ``"H2"``, ``"Hv"``, or ``"robust"`` (mean over
        realizations, :func:`calib.frf.robust.estimate_frf_realizations`).
    Gff : array, shape (n_freq,)
        Force auto-spectrum [force^2/Hz].
    Gyy : array, shape (n_outputs, n_freq)
        Response auto-spectra [response^2/Hz].
    Gfy : complex array, shape (n_outputs, n_freq)
        Force-to-response cross-spectra ``E[conj(F) Y]`` [force response/Hz].
    lines : array of int, shape (n_lines,), or None
        Excited DFT line indices into ``freq_hz`` (periodic excitation);
        None for random excitation.
    """

    freq_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    n_averages: int
    estimator: str
    Gff: np.ndarray
    Gyy: np.ndarray
    Gfy: np.ndarray
    lines: np.ndarray | None = None

    def __post_init__(self) -> None:
        freq = np.asarray(self.freq_hz, dtype=float)
        if freq.ndim != 1 or freq.size == 0:
            raise CalibInputError(f"freq_hz: expected shape (n_freq,), got {freq.shape}")
        H = np.asarray(self.H, dtype=complex)
        if H.ndim != 2 or H.shape[1] != freq.size:
            raise CalibInputError(f"H: expected shape (n_outputs, {freq.size}), got {H.shape}")
        arrays = {
            "coherence": (np.asarray(self.coherence, dtype=float), H.shape),
            "Gff": (np.asarray(self.Gff, dtype=float), freq.shape),
            "Gyy": (np.asarray(self.Gyy, dtype=float), H.shape),
            "Gfy": (np.asarray(self.Gfy, dtype=complex), H.shape),
        }
        for name, (arr, shape) in arrays.items():
            if arr.shape != shape:
                raise CalibInputError(f"{name}: expected shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        integer(self.n_averages, "n_averages", 1)
        if self.estimator not in (*ESTIMATORS, ROBUST):
            raise CalibInputError(
                f"estimator: expected one of {', '.join((*ESTIMATORS, ROBUST))}, "
                f"got {self.estimator!r}"
            )
        lines = None if self.lines is None else line_indices(self.lines, freq.size)
        object.__setattr__(self, "freq_hz", freq)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "n_averages", int(self.n_averages))
        object.__setattr__(self, "lines", lines)

    @property
    def n_outputs(self) -> int:
        """Number of responses."""
        return self.H.shape[0]

    def random_error(self) -> np.ndarray:
        """Normalized random error of ``|H|`` (Bendat and Piersol).

        ``eps = sqrt((1 - gamma^2) / (2 gamma^2 n_d))`` with ``gamma^2`` the
        coherence and ``n_d = n_averages``: the standard deviation of
        ``|H|`` relative to ``|H|``, and also the standard deviation of the
        phase in rad. Valid for H1 with noise on the response; an
        approximation for small errors (eps below about 0.2) and for more
        than a few averages (with 4 averages the coherence estimate itself is
        unreliable).

        Returns
        -------
        array, shape (n_outputs, n_freq)
            Dimensionless; inf where the coherence is 0, NaN where it is NaN.
        """
        g2 = np.clip(self.coherence, 0.0, 1.0)
        ratio = divide(1.0 - g2, 2.0 * g2 * self.n_averages)
        ratio[(g2 == 0) & np.isfinite(self.coherence)] = np.inf
        return np.sqrt(ratio)


def _estimate_periodic(f, y, fs, period, skip, estimator, lines) -> FRFEstimate:
    F = periodic_blocks(f, period, skip, "force")  # (n_blocks, n_freq)
    Y = periodic_blocks(y, period, skip, "response")  # (n_out, n_blocks, n_freq)
    Gff, Gyy, Gfy = block_spectra(F, Y, density_scale(fs, period, float(period)))
    n_freq = period // 2 + 1
    idx = excited_lines(Gff, lines, n_freq)
    H, coherence = frf_from_spectra(Gff[idx], Gyy[:, idx], Gfy[:, idx], estimator)
    return FRFEstimate(
        freq_hz=np.arange(n_freq) * fs / period,
        H=scatter_lines(H, idx, n_freq),
        coherence=scatter_lines(coherence, idx, n_freq),
        n_averages=F.shape[0],
        estimator=estimator,
        Gff=Gff,
        Gyy=Gyy,
        Gfy=Gfy,
        lines=idx,
    )


def _estimate_welch(f, y, fs, estimator, window, nperseg, overlap, detrend) -> FRFEstimate:
    n = f.size
    if isinstance(overlap, bool) or not isinstance(overlap, Real) or not 0 <= float(overlap) < 1:
        raise CalibInputError(f"overlap: expected a fraction 0 <= overlap < 1, got {overlap!r}")
    if detrend is None or detrend is False:
        detrend = False
    elif detrend not in ("constant", "linear"):
        raise CalibInputError(f"detrend: expected None, 'constant' or 'linear', got {detrend!r}")
    win = "hann" if window is None else window
    if isinstance(win, np.ndarray | list):
        win = real_samples(win, "window")
        if win.ndim != 1:
            raise CalibInputError(f"window: expected a 1-D array of samples, got {win.shape}")
        if nperseg is None:
            nperseg = win.size
    if nperseg is None:
        nperseg = default_nperseg(n, float(overlap))
    nperseg = integer(nperseg, "nperseg", 2)
    if nperseg > n:
        raise CalibInputError(f"nperseg: expected at most the {n} samples, got {nperseg}")
    noverlap = min(round(overlap * nperseg), nperseg - 1)
    freq, Gff, Gyy, Gfy = welch_spectra(f, y, fs, win, nperseg, noverlap, detrend)
    H, coherence = frf_from_spectra(Gff, Gyy, Gfy, estimator)
    return FRFEstimate(
        freq_hz=freq,
        H=H,
        coherence=coherence,
        n_averages=welch_segments(n, nperseg, noverlap),
        estimator=estimator,
        Gff=Gff,
        Gyy=Gyy,
        Gfy=Gfy,
        lines=None,
    )


def estimate_frf(
    force: np.ndarray,
    response: np.ndarray,
    fs: float,
    *,
    period: int | None = None,
    skip_periods: int = 0,
    estimator: str = "H1",
    window: str | tuple | np.ndarray | None = None,
    nperseg: int | None = None,
    overlap: float = 0.5,
    detrend: str | None = None,
    lines: np.ndarray | None = None,
) -> FRFEstimate:
    """FRFs from one force to several responses, by averaging auto and cross spectra.

    Parameters
    ----------
    force : array, shape (n_samples,)
        Force [N] (any unit; H is response unit per force unit).
    response : array, shape (n_outputs, n_samples) or (n_samples,)
        Responses (accelerations [m/s^2] for inertance) sampled with the force.
    fs : float
        Sampling frequency [Hz].
    period : int, optional
        Samples per period of a periodic excitation (>= 2). Given: the first
        ``skip_periods`` periods are dropped, the rest is cut into whole
        periods (a trailing partial period is ignored), each period is one
        rectangular-window FFT block, and ``freq_hz`` are the DFT lines
        ``k fs / period``, k = 0 .. period // 2. Several realizations of a
        random-phase multisine go one at a time or through
        :func:`calib.frf.robust.estimate_frf_realizations`. Omitted: random excitation, Welch
        averaging.
    skip_periods : int
        Leading periods to discard (transient; see
        ``bench.vibration.excitation.transient_periods``). Periodic only.
    estimator : {"H1", "H2", "Hv"}
        ``H1 = Gfy / Gff`` (unbiased with response noise), ``H2 = Gyy / Gyf``
        (unbiased with force noise; biased upward where the response is
        small, e.g. antiresonances, when the response is noisy), ``Hv`` the
        total-least-squares estimate, per output
        ``(Gyy - Gff + sqrt((Gff - Gyy)^2 + 4 |Gfy|^2)) / (2 Gyf)``, whose
        magnitude lies between those of H1 and H2. Hv weights force and
        response noise equally in their own units: scale the signals so that
        their noise levels are comparable for it to be meaningful.
    window : str, tuple or array, optional
        Welch window (``scipy.signal.get_window`` spec or samples);
        default ``"hann"``. Periodic excitation always uses a rectangular
        window: leave it None.
    nperseg : int, optional
        Welch segment length; default the largest power of two giving at
        least 8 segments, at most 2**14. See the module docstring on bias.
    overlap : float
        Welch segment overlap fraction, 0 <= overlap < 1 (ignored when
        periodic).
    detrend : {None, "constant", "linear"}
        Welch segment detrending; None: none. Periodic blocks are never
        detrended (it would break their periodicity): leave it None.
    lines : array of int, optional
        Excited DFT line indices (e.g. ``Multisine.lines``), periodic only.
        Default: the lines whose force auto-spectrum exceeds
        :data:`calib.frf.averaging.EXCITED_REL_POWER` times its maximum. H and the coherence are
        NaN on the other lines.

    Returns
    -------
    FRFEstimate
        ``n_averages`` is the number of periods (or Welch segments).

    Raises
    ------
    CalibInputError (a ValueError)
        On a bad argument; the message names it.
    """
    f, y = _signals(force, response)
    fs = positive(fs, "fs")
    if estimator not in ESTIMATORS:
        raise CalibInputError(
            f"estimator: expected one of {', '.join(ESTIMATORS)}, got {estimator!r}"
        )
    if period is None:
        if lines is not None:
            raise CalibInputError("lines: only meaningful with periodic excitation (period)")
        if skip_periods != 0:
            raise CalibInputError("skip_periods: only meaningful with periodic excitation")
        return _estimate_welch(f, y, fs, estimator, window, nperseg, overlap, detrend)
    period = integer(period, "period", 2)
    skip = integer(skip_periods, "skip_periods", 0)
    for name, value in (("window", window), ("nperseg", nperseg), ("detrend", detrend)):
        if value is not None:
            raise CalibInputError(
                f"{name}: periodic estimation uses one rectangular-window block per period "
                f"without detrending; leave {name} None"
            )
    return _estimate_periodic(f, y, fs, period, skip, estimator, lines)
