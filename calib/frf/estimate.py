"""FRF estimation from shaker tests: spectra, H1/H2/Hv, coherence, noise and distortion.

Thesis section 3.3.1 measures inertance FRFs (acceleration over force) with
periodic random shaker excitation and ensemble averaging. This module turns
force and response time series, real or simulated, into those FRFs:

- :func:`estimate_frf`: one record. With ``period`` (periodic excitation,
  e.g. a multisine on the DFT grid of the period) the leading transient
  periods are dropped, each remaining whole period is one rectangular-window
  FFT block, and the spectra are averaged over blocks: once the transient
  has decayed this is leakage-free on the DFT lines ``k fs / period``.
  Without ``period`` (random excitation) it is Welch averaging.
- :func:`estimate_frf_realizations`: several independent random-phase
  realizations of P periods each, with the noise and nonlinear-distortion
  variances of Pintelon and Schoukens' robust method.
- conversions between inertance, mobility and receptance, and zero-phase
  anti-alias filtering and decimation.

Spectra are one-sided densities, ``G_xy(f_k) = (2 / (fs N_w)) E[conj(X_k) Y_k]``
for a block of DFT ``X`` with ``N_w = sum(w**2)`` (the ``scipy.signal.csd``
``scaling="density"`` convention; DC and Nyquist not doubled), in
``unit_x unit_y / Hz``. ``Gfy`` is force-to-response, so ``H1 = Gfy / Gff``.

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

Random error (Bendat and Piersol): the normalized random error of ``|H1|``
is ``sqrt((1 - gamma^2) / (2 gamma^2 n_d))`` with ``gamma^2`` the ordinary
coherence and ``n_d`` the number of averages; the phase error in rad has the
same value (:meth:`FRFEstimate.random_error`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from scipy import signal as sps

from calib.errors import CalibInputError

__all__ = [
    "ESTIMATORS",
    "EXCITED_REL_POWER",
    "FRFEstimate",
    "NoiseDistortion",
    "antialias_lowpass",
    "decimate",
    "estimate_frf",
    "estimate_frf_realizations",
    "inertance_to_mobility",
    "inertance_to_receptance",
    "mobility_to_inertance",
    "receptance_to_inertance",
]

ESTIMATORS = ("H1", "H2", "Hv")
"""Single-record estimator names accepted by :func:`estimate_frf`."""

EXCITED_REL_POWER = 1e-8
"""A DFT line counts as excited when its force auto-spectrum exceeds this
fraction of the largest one (-80 dB), unless the lines are given."""

_ROBUST = "robust"
_ATTENUATION_DB = 80.0


# ---------------------------------------------------------------- validation


def _positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise CalibInputError(f"{name}: expected a finite number, got {value!r}")
    if value <= 0:
        raise CalibInputError(f"{name}: expected a value > 0, got {value!r}")
    return float(value)


def _integer(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise CalibInputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise CalibInputError(f"{name}: expected an integer >= {minimum}, got {value}")
    return int(value)


def _real_array(x, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if np.iscomplexobj(arr):
        raise CalibInputError(f"{name}: expected real samples, got complex")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise CalibInputError(f"{name}: expected finite samples, found {bad} NaN or inf")
    return arr


def _signals(force, response) -> tuple[np.ndarray, np.ndarray]:
    """Validate one record: force (n,), response (n_outputs, n) or (n,)."""
    f = _real_array(force, "force")
    y = _real_array(response, "response")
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


def _divide(num, den) -> np.ndarray:
    """``num / den`` with NaN (no warning) where ``den == 0``."""
    num, den = np.asarray(num), np.asarray(den)
    shape = np.broadcast_shapes(num.shape, den.shape)
    out = np.full(shape, np.nan, dtype=np.result_type(num, den, float))
    np.divide(num, den, out=out, where=np.broadcast_to(den != 0, shape))
    return out


def _line_indices(lines, n_freq: int) -> np.ndarray:
    idx = np.asarray(lines)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise CalibInputError("lines: expected a non-empty 1-D array of DFT line indices")
    if np.any(np.diff(idx) <= 0) or idx[0] < 0 or idx[-1] >= n_freq:
        raise CalibInputError(
            f"lines: expected increasing indices in 0 .. {n_freq - 1}, got {idx[0]} .. {idx[-1]}"
        )
    return idx.astype(int)


# ---------------------------------------------------------------- records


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
        realizations, :func:`estimate_frf_realizations`).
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
        _integer(self.n_averages, "n_averages", 1)
        if self.estimator not in (*ESTIMATORS, _ROBUST):
            raise CalibInputError(
                f"estimator: expected one of {', '.join((*ESTIMATORS, _ROBUST))}, "
                f"got {self.estimator!r}"
            )
        lines = None if self.lines is None else _line_indices(self.lines, freq.size)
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
        ratio = _divide(1.0 - g2, 2.0 * g2 * self.n_averages)
        ratio[(g2 == 0) & np.isfinite(self.coherence)] = np.inf
        return np.sqrt(ratio)


@dataclass(frozen=True, eq=False)
class NoiseDistortion:
    """Noise and nonlinear-distortion variances of an FRF averaged over realizations.

    All variances are of the returned (realization-averaged) FRF ``H``, in
    ``|H unit|^2``; multiply by ``n_realizations`` for those of the FRF of a
    single realization (``n_realizations * var_distortion`` is the variance
    of the stochastic nonlinear contribution of one realization).

    Attributes
    ----------
    freq_hz : array, shape (n_freq,)
        DFT line frequencies ``k fs / period`` [Hz].
    lines : array of int, shape (n_lines,)
        Excited lines; every array is NaN on the other lines.
    var_noise : array, shape (n_outputs, n_freq)
        Noise variance, from the scatter over periods within realizations.
    var_total : array, shape (n_outputs, n_freq)
        Total variance (noise + stochastic nonlinear distortion), from the
        scatter over realizations.
    var_distortion : array, shape (n_outputs, n_freq)
        ``max(var_total - var_noise, 0)``.
    n_realizations, n_periods : int
        Realizations and periods per realization used.
    """

    freq_hz: np.ndarray
    lines: np.ndarray
    var_noise: np.ndarray
    var_total: np.ndarray
    var_distortion: np.ndarray
    n_realizations: int
    n_periods: int

    def __post_init__(self) -> None:
        freq = np.asarray(self.freq_hz, dtype=float)
        if freq.ndim != 1:
            raise CalibInputError(f"freq_hz: expected shape (n_freq,), got {freq.shape}")
        object.__setattr__(self, "freq_hz", freq)
        object.__setattr__(self, "lines", _line_indices(self.lines, freq.size))
        shape = None
        for name in ("var_noise", "var_total", "var_distortion"):
            arr = np.asarray(getattr(self, name), dtype=float)
            shape = arr.shape if shape is None else shape
            if arr.ndim != 2 or arr.shape[1] != freq.size or arr.shape != shape:
                raise CalibInputError(
                    f"{name}: expected shape (n_outputs, {freq.size}) like var_noise, "
                    f"got {arr.shape}"
                )
            if np.any(arr < 0):
                raise CalibInputError(f"{name}: expected variances >= 0")
            object.__setattr__(self, name, arr)
        _integer(self.n_realizations, "n_realizations", 2)
        _integer(self.n_periods, "n_periods", 2)


# ---------------------------------------------------------------- estimation


def _density_scale(fs: float, n: int, window_power: float) -> np.ndarray:
    """One-sided density factors for the ``n // 2 + 1`` lines of an n-sample block."""
    scale = np.full(n // 2 + 1, 2.0 / (fs * window_power))
    scale[0] /= 2.0
    if n % 2 == 0:
        scale[-1] /= 2.0
    return scale


def _frf(Gff, Gyy, Gfy, estimator: str) -> tuple[np.ndarray, np.ndarray]:
    """H and ordinary coherence from auto/cross spectra (any trailing line axis)."""
    coherence = _divide(np.abs(Gfy) ** 2, Gff * Gyy).real
    if estimator == "H1":
        H = _divide(Gfy, Gff)
    elif estimator == "H2":
        H = _divide(Gyy, np.conj(Gfy))
    else:
        # Hv: the eigenvector (total least squares) solution for one input,
        # H = (Gyy - Gff + sqrt((Gff - Gyy)^2 + 4 |Gfy|^2)) / (2 Gyf), written
        # without cancellation: for a = Gyy - Gff < 0, (a + r) / (2 Gyf) equals
        # 2 Gfy / (r - a) since (a + r)(r - a) = 4 |Gfy|^2.
        a = Gyy - Gff
        r = np.hypot(a, 2.0 * np.abs(Gfy))
        H = np.where(a >= 0, _divide(a + r, 2.0 * np.conj(Gfy)), _divide(2.0 * Gfy, r - a))
    return H, coherence


def _periodic_blocks(x: np.ndarray, period: int, skip: int, name: str) -> np.ndarray:
    """DFTs of the whole periods after ``skip``: shape x.shape[:-1] + (n_blocks, n_freq)."""
    n_blocks = x.shape[-1] // period - skip
    if n_blocks < 1:
        raise CalibInputError(
            f"skip_periods: {x.shape[-1]} samples of {name} hold "
            f"{x.shape[-1] // period} whole periods of {period}; after skipping {skip} "
            "none is left"
        )
    seg = x[..., skip * period : (skip + n_blocks) * period]
    return np.fft.rfft(seg.reshape(*x.shape[:-1], n_blocks, period), axis=-1)


def _excited(Gff: np.ndarray, lines, n_freq: int) -> np.ndarray:
    if lines is not None:
        return _line_indices(lines, n_freq)
    top = np.max(Gff)
    if top <= 0:
        raise CalibInputError("force: the force is zero on every DFT line")
    return np.flatnonzero(Gff > EXCITED_REL_POWER * top)


def _scatter(values: np.ndarray, idx: np.ndarray, n_freq: int) -> np.ndarray:
    out = np.full((*values.shape[:-1], n_freq), np.nan, dtype=values.dtype)
    out[..., idx] = values
    return out


def _estimate_periodic(f, y, fs, period, skip, estimator, lines) -> FRFEstimate:
    F = _periodic_blocks(f, period, skip, "force")  # (n_blocks, n_freq)
    Y = _periodic_blocks(y, period, skip, "response")  # (n_out, n_blocks, n_freq)
    scale = _density_scale(fs, period, float(period))
    Gff = scale * np.mean(np.abs(F) ** 2, axis=0)
    Gyy = scale * np.mean(np.abs(Y) ** 2, axis=1)
    Gfy = scale * np.mean(np.conj(F) * Y, axis=1)
    n_freq = period // 2 + 1
    idx = _excited(Gff, lines, n_freq)
    H, coherence = _frf(Gff[idx], Gyy[:, idx], Gfy[:, idx], estimator)
    return FRFEstimate(
        freq_hz=np.arange(n_freq) * fs / period,
        H=_scatter(H, idx, n_freq),
        coherence=_scatter(coherence, idx, n_freq),
        n_averages=F.shape[0],
        estimator=estimator,
        Gff=Gff,
        Gyy=Gyy,
        Gfy=Gfy,
        lines=idx,
    )


def _welch_segments(n: int, nperseg: int, noverlap: int) -> int:
    return 0 if n < nperseg else (n - noverlap) // (nperseg - noverlap)


def _default_nperseg(n: int, overlap: float) -> int:
    """Largest power of two <= 2**14 giving at least 8 Welch segments."""
    for m in range(14, 3, -1):
        p = 2**m
        if _welch_segments(n, p, round(overlap * p)) >= 8:
            return p
    raise CalibInputError(
        f"response: {n} samples are too few for 8 Welch segments of at least 16 samples; "
        "pass nperseg explicitly"
    )


def _estimate_welch(f, y, fs, estimator, window, nperseg, overlap, detrend) -> FRFEstimate:
    n = f.size
    if isinstance(overlap, bool) or not isinstance(overlap, Real) or not 0 <= overlap < 1:
        raise CalibInputError(f"overlap: expected a fraction 0 <= overlap < 1, got {overlap!r}")
    if detrend is None or detrend is False:
        detrend = False
    elif detrend not in ("constant", "linear"):
        raise CalibInputError(f"detrend: expected None, 'constant' or 'linear', got {detrend!r}")
    win = "hann" if window is None else window
    if isinstance(win, np.ndarray | list):
        win = _real_array(win, "window")
        if win.ndim != 1:
            raise CalibInputError(f"window: expected a 1-D array of samples, got {win.shape}")
        if nperseg is None:
            nperseg = win.size
    if nperseg is None:
        nperseg = _default_nperseg(n, float(overlap))
    nperseg = _integer(nperseg, "nperseg", 2)
    if nperseg > n:
        raise CalibInputError(f"nperseg: expected at most the {n} samples, got {nperseg}")
    noverlap = min(round(overlap * nperseg), nperseg - 1)
    kw = dict(fs=fs, nperseg=nperseg, noverlap=noverlap, detrend=detrend, scaling="density")
    try:
        freq, Gff = sps.welch(f, window=win, **kw)
        _, Gyy = sps.welch(y, window=win, axis=-1, **kw)
        _, Gfy = sps.csd(f[None, :], y, window=win, axis=-1, **kw)
    except ValueError as exc:
        raise CalibInputError(f"window: {exc}") from None
    H, coherence = _frf(Gff, Gyy, Gfy, estimator)
    return FRFEstimate(
        freq_hz=freq,
        H=H,
        coherence=coherence,
        n_averages=_welch_segments(n, nperseg, noverlap),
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
        :func:`estimate_frf_realizations`. Omitted: random excitation, Welch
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
        :data:`EXCITED_REL_POWER` times its maximum. H and the coherence are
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
    fs = _positive(fs, "fs")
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
    period = _integer(period, "period", 2)
    skip = _integer(skip_periods, "skip_periods", 0)
    for name, value in (("window", window), ("nperseg", nperseg), ("detrend", detrend)):
        if value is not None:
            raise CalibInputError(
                f"{name}: periodic estimation uses one rectangular-window block per period "
                f"without detrending; leave {name} None"
            )
    return _estimate_periodic(f, y, fs, period, skip, estimator, lines)


def estimate_frf_realizations(
    force: np.ndarray,
    response: np.ndarray,
    fs: float,
    *,
    period: int,
    skip_periods: int = 0,
    lines: np.ndarray | None = None,
) -> tuple[FRFEstimate, NoiseDistortion]:
    """FRF, noise and nonlinear distortion from M realizations of P periods (robust method).

    Pintelon and Schoukens' robust method for random-phase multisines
    (R. Pintelon and J. Schoukens, *System Identification: A Frequency
    Domain Approach*, 2nd ed., Wiley-IEEE Press, 2012, ch. 3-4; J. Schoukens,
    M. Vaes and R. Pintelon, "Linear system identification in a nonlinear
    setting", IEEE Control Systems Magazine 36(3), 2016, pp. 38-69). With
    ``F[m, p]``, ``Y[m, p]`` the DFTs of period p of realization m (after the
    skipped transient periods):

    - per realization, the spectra are averaged over periods and
      ``G[m] = mean_p Y[m, p] / mean_p F[m, p]`` (H1 of that realization
      when the force repeats exactly);
    - its noise variance, from the scatter over periods, is
      ``sum_p |dY - G[m] dF|^2 / (P (P - 1) |mean_p F[m, p]|^2)`` with
      ``dY = Y[m, p] - mean_p Y[m, p]`` and ``dF`` likewise (force and
      response noise both count);
    - ``H = mean_m G[m]``, with noise variance ``sum_m var_noise[m] / M^2``
      and total variance ``sum_m |G[m] - H|^2 / (M (M - 1))``: the
      realizations differ by noise and by the stochastic nonlinear
      distortions, which change with the random phases;
    - distortion variance = total - noise, clipped at 0.

    Parameters
    ----------
    force : array, shape (n_realizations, n_samples)
        Force of each realization [N].
    response : array, shape (n_realizations, n_outputs, n_samples)
        Responses of each realization; shape (n_realizations, n_samples)
        for a single output.
    fs : float
        Sampling frequency [Hz].
    period : int
        Samples per period (>= 2).
    skip_periods : int
        Leading periods of every realization to discard (transient).
    lines : array of int, optional
        Excited DFT line indices; default as in :func:`estimate_frf`, and a
        line is kept only if every realization excites it.

    Returns
    -------
    frf : FRFEstimate
        ``H`` as above (``estimator="robust"``); spectra and coherence
        averaged over all ``M P`` blocks (so the coherence also drops with
        nonlinear distortion); NaN on lines not excited.
    noise : NoiseDistortion
        Variances of ``H`` per output and line; NaN on lines not excited.

    Raises
    ------
    CalibInputError (a ValueError)
        On a bad argument, fewer than 2 realizations, or fewer than 2
        periods left per realization.
    """
    fs = _positive(fs, "fs")
    period = _integer(period, "period", 2)
    skip = _integer(skip_periods, "skip_periods", 0)
    f = _real_array(force, "force")
    y = _real_array(response, "response")
    if f.ndim != 2:
        raise CalibInputError(f"force: expected shape (n_realizations, n_samples), got {f.shape}")
    if y.ndim == 2:
        y = y[:, None, :]
    if y.ndim != 3 or y.shape[0] != f.shape[0] or y.shape[2] != f.shape[1] or y.shape[1] == 0:
        raise CalibInputError(
            f"response: expected shape ({f.shape[0]}, n_outputs, {f.shape[1]}) to match force, "
            f"got {np.shape(response)}"
        )
    M = f.shape[0]
    if M < 2:
        raise CalibInputError(f"force: expected at least 2 realizations (rows), got {M}")
    F = _periodic_blocks(f, period, skip, "force")  # (M, P, K)
    Y = _periodic_blocks(y, period, skip, "response")  # (M, O, P, K)
    P = F.shape[1]
    if P < 2:
        raise CalibInputError(
            f"skip_periods: expected at least 2 periods left per realization, got {P}"
        )
    n_freq = period // 2 + 1
    scale = _density_scale(fs, period, float(period))
    Gff = scale * np.mean(np.abs(F) ** 2, axis=(0, 1))
    Gyy = scale * np.mean(np.abs(Y) ** 2, axis=(0, 2))
    Gfy = scale * np.mean(np.conj(F)[:, None] * Y, axis=(0, 2))

    F_mean = F.mean(axis=1)  # (M, K)
    power = np.abs(F_mean) ** 2
    idx = _excited(Gff, lines, n_freq)
    idx = idx[np.all(power[:, idx] > EXCITED_REL_POWER * np.max(power), axis=0)]
    if idx.size == 0:
        raise CalibInputError("force: no DFT line is excited in every realization")

    Fv, Yv, Fm = F[..., idx], Y[..., idx], F_mean[:, idx]
    Ym = Yv.mean(axis=2)  # (M, O, L)
    G = Ym / Fm[:, None]  # (M, O, L)
    E = (Yv - Ym[:, :, None]) - G[:, :, None] * (Fv - Fm[:, None])[:, None]
    var_noise_m = np.sum(np.abs(E) ** 2, axis=2) / (P * (P - 1) * np.abs(Fm[:, None]) ** 2)
    H = G.mean(axis=0)
    var_noise = var_noise_m.sum(axis=0) / M**2
    var_total = np.sum(np.abs(G - H) ** 2, axis=0) / (M * (M - 1))
    var_dist = np.maximum(var_total - var_noise, 0.0)
    _, coherence = _frf(Gff[idx], Gyy[:, idx], Gfy[:, idx], "H1")

    freq_hz = np.arange(n_freq) * fs / period
    frf = FRFEstimate(
        freq_hz=freq_hz,
        H=_scatter(H, idx, n_freq),
        coherence=_scatter(coherence, idx, n_freq),
        n_averages=M * P,
        estimator=_ROBUST,
        Gff=Gff,
        Gyy=Gyy,
        Gfy=Gfy,
        lines=idx,
    )
    noise = NoiseDistortion(
        freq_hz=freq_hz,
        lines=idx,
        var_noise=_scatter(var_noise, idx, n_freq),
        var_total=_scatter(var_total, idx, n_freq),
        var_distortion=_scatter(var_dist, idx, n_freq),
        n_realizations=M,
        n_periods=P,
    )
    return frf, noise


# ---------------------------------------------------------------- conversions


def _omega(H, freq_hz) -> tuple[np.ndarray, np.ndarray]:
    H = np.asarray(H)
    f = np.asarray(freq_hz, dtype=float)
    if f.ndim != 1 or not np.all(np.isfinite(f)):
        raise CalibInputError("freq_hz: expected a 1-D array of finite frequencies [Hz]")
    if H.ndim == 0 or H.shape[-1] != f.size:
        raise CalibInputError(
            f"H: expected the last axis to have one value per frequency ({f.size}), "
            f"got shape {H.shape}"
        )
    return H, 2.0 * np.pi * f


def inertance_to_mobility(H: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """Mobility ``H / (j w)`` [(m/s)/N] from inertance [(m/s^2)/N].

    Parameters
    ----------
    H : complex array, shape (..., n_freq)
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz]; ``w = 2 pi freq_hz``.

    Returns
    -------
    complex array, shape (..., n_freq)
        NaN (no warning) at ``w = 0``.
    """
    H, w = _omega(H, freq_hz)
    return _divide(H, 1j * w)


def inertance_to_receptance(H: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """Receptance ``H / (-w^2)`` [m/N] from inertance [(m/s^2)/N]; NaN at ``w = 0``.

    Shapes as in :func:`inertance_to_mobility`.
    """
    H, w = _omega(H, freq_hz)
    return _divide(H, (-(w**2)).astype(complex))


def mobility_to_inertance(H: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """Inertance ``j w H`` [(m/s^2)/N] from mobility [(m/s)/N].

    Shapes as in :func:`inertance_to_mobility`.
    """
    H, w = _omega(H, freq_hz)
    return H * (1j * w)


def receptance_to_inertance(H: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """Inertance ``-w^2 H`` [(m/s^2)/N] from receptance [m/N].

    Shapes as in :func:`inertance_to_mobility`.
    """
    H, w = _omega(H, freq_hz)
    return H * (-(w**2)).astype(complex)


# ---------------------------------------------------------------- filtering


def _lowpass_taps(pass_edge: float, stop_edge: float) -> np.ndarray:
    """Odd-length Kaiser-window FIR low-pass; edges relative to the Nyquist frequency.

    Passband ripple and stopband attenuation both about 1e-4 (80 dB).
    """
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
        ``ceil(n / factor)`` samples along ``axis``.
    """
    x = _real_array(x, "x")
    q = _integer(factor, "factor", 1)
    if x.ndim == 0:
        raise CalibInputError("x: expected an array of samples")
    if q == 1:
        return x.copy()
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
    """
    x = _real_array(x, "x")
    fs = _positive(fs, "fs")
    cutoff = _positive(cutoff_hz, "cutoff_hz")
    if x.ndim == 0:
        raise CalibInputError("x: expected an array of samples")
    if 1.25 * cutoff >= fs / 2:
        raise CalibInputError(
            f"cutoff_hz: expected below 0.8 fs / 2 = {0.4 * fs:g} Hz, got {cutoff:g}"
        )
    nyq = fs / 2
    taps = _lowpass_taps(cutoff / nyq, 1.25 * cutoff / nyq)
    half = (taps.size - 1) // 2
    y = sps.upfirdn(taps, x, up=1, down=1, axis=axis)
    return np.take(y, np.arange(half, half + x.shape[axis]), axis=axis)
