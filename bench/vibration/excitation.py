"""Shaker excitation signals: multisines, periodic random, band-limited random.

Thesis section 3.3.1 drives the robot with periodic random force through a
shaker and estimates inertance FRFs by ensemble averaging. The signals here
are the virtual lab's version of that excitation:

- :func:`multisine`: one period of a sum of sines on the DFT grid of the
  period (``f_k = k fs / period``), random or Schroeder phases. Once the
  transient has decayed, the response is periodic too and a rectangular
  window over whole periods is leakage-free.
- :func:`periodic_random`: independent random-phase multisines
  (realizations), each repeated for several periods: the input of
  :func:`calib.frf.robust.estimate_frf_realizations`.
- :func:`band_limited_random`: Gaussian noise for Welch averaging.
- :func:`transient_periods` and :func:`choose_periodic_settings`: how long a
  period must be and how many periods to discard.

Every random draw comes from a ``np.random.Generator`` passed in; the same
seed gives the same signal bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from numbers import Real

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer, positive

__all__ = [
    "Multisine",
    "PeriodicSettings",
    "band_limited_random",
    "choose_periodic_settings",
    "multisine",
    "periodic_random",
    "transient_periods",
]

PHASES = ("random", "schroeder")


def _generator(rng, name: str = "rng") -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise CalibInputError(
            f"{name}: expected a numpy.random.Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )
    return rng


def _band(f_min, f_max, fs: float) -> tuple[float, float]:
    """Validate a frequency band [Hz] against the Nyquist frequency."""
    if isinstance(f_min, bool) or not isinstance(f_min, Real) or not math.isfinite(f_min):
        raise CalibInputError(f"f_min: expected a finite number of Hz, got {f_min!r}")
    if f_min < 0:
        raise CalibInputError(f"f_min: expected >= 0 Hz, got {f_min}")
    f_max = positive(f_max, "f_max")
    if f_max <= f_min:
        raise CalibInputError(f"f_max: expected > f_min = {f_min} Hz, got {f_max}")
    if f_max > fs / 2:
        raise CalibInputError(f"f_max: expected <= fs / 2 = {fs / 2} Hz, got {f_max}")
    return float(f_min), f_max


def _lines_in_band(f_min: float, f_max: float, fs: float, period: int) -> np.ndarray:
    """DFT lines ``k`` of a ``period``-sample grid with ``f_min <= k fs / period <= f_max``.

    DC (k = 0) and the Nyquist line (k = period / 2) are never excited: a
    sine there has no well-defined phase.
    """
    df = fs / period
    eps = 1e-9
    k_lo = max(1, math.ceil(f_min / df - eps))
    k_hi = min((period - 1) // 2, math.floor(f_max / df + eps))
    return np.arange(k_lo, k_hi + 1, dtype=int)


@dataclass(frozen=True, eq=False)
class Multisine:
    """One period of a multisine on the DFT grid.

    Attributes
    ----------
    signal : array, shape (period,)
        One period of the signal, in the unit of ``rms`` (e.g. N).
    lines : array of int, shape (n_lines,)
        Excited DFT lines ``k`` (1 <= k < period / 2), increasing.
    freq_hz : array, shape (n_lines,)
        Their frequencies ``k fs / period`` [Hz].
    fs : float
        Sampling frequency [Hz].
    period : int
        Samples per period.
    """

    signal: np.ndarray
    lines: np.ndarray
    freq_hz: np.ndarray
    fs: float
    period: int

    def __post_init__(self) -> None:
        fs = positive(self.fs, "fs")
        period = integer(self.period, "period", 2)
        signal = np.asarray(self.signal, dtype=float)
        if signal.shape != (period,) or not np.all(np.isfinite(signal)):
            raise CalibInputError(
                f"signal: expected {period} finite samples (one period), got shape {signal.shape}"
            )
        lines = np.asarray(self.lines)
        if lines.ndim != 1 or lines.size == 0 or not np.issubdtype(lines.dtype, np.integer):
            raise CalibInputError("lines: expected a non-empty 1-D array of DFT line indices")
        if np.any(np.diff(lines) <= 0) or lines[0] < 1 or 2 * lines[-1] >= period:
            raise CalibInputError(
                f"lines: expected increasing indices in 1 .. {(period - 1) // 2}, "
                f"got {lines[0]} .. {lines[-1]}"
            )
        freq_hz = np.asarray(self.freq_hz, dtype=float)
        if freq_hz.shape != lines.shape or not np.allclose(freq_hz, lines * fs / period):
            raise CalibInputError("freq_hz: expected lines * fs / period, one per line")
        object.__setattr__(self, "signal", signal)
        object.__setattr__(self, "lines", lines.astype(int))
        object.__setattr__(self, "freq_hz", freq_hz)
        object.__setattr__(self, "fs", fs)
        object.__setattr__(self, "period", period)

    @property
    def period_s(self) -> float:
        """Duration of one period [s]."""
        return self.period / self.fs

    @property
    def rms(self) -> float:
        """Root mean square of one period (unit of the signal)."""
        return float(np.sqrt(np.mean(self.signal**2)))

    @property
    def crest_factor(self) -> float:
        """Peak over RMS of the sampled period (dimensionless, >= 1)."""
        return float(np.max(np.abs(self.signal)) / self.rms)

    def tile(self, n_periods: int) -> np.ndarray:
        """The signal repeated ``n_periods`` times, shape (n_periods * period,)."""
        return np.tile(self.signal, integer(n_periods, "n_periods", 1))


def _amplitudes(amplitude_spectrum, freq_hz: np.ndarray) -> np.ndarray:
    if amplitude_spectrum is None:
        return np.ones(freq_hz.size)
    if callable(amplitude_spectrum):
        amp = np.asarray(amplitude_spectrum(freq_hz), dtype=float)
    else:
        amp = np.asarray(amplitude_spectrum, dtype=float)
    if amp.shape != freq_hz.shape:
        raise CalibInputError(
            f"amplitude_spectrum: expected one amplitude per excited line "
            f"({freq_hz.size}), got shape {amp.shape}"
        )
    if not np.all(np.isfinite(amp)) or np.any(amp <= 0):
        raise CalibInputError(
            "amplitude_spectrum: expected finite amplitudes > 0 "
            "(narrow f_min .. f_max to leave lines out)"
        )
    return amp


def _schroeder_phases(amp: np.ndarray) -> np.ndarray:
    """Schroeder (1970) phases for line powers ``amp**2``.

    ``phi_k = -2 pi sum_{l<k} (k - l) p_l`` with ``p_l = amp_l**2 / sum amp**2``;
    for a flat spectrum of F lines this is ``phi_k = -k (k - 1) pi / F``,
    k = 1 .. F counting the excited lines.
    """
    p = amp**2 / np.sum(amp**2)
    k = np.arange(1, amp.size + 1)
    # sum_{l<k} (k - l) p_l = k C_{k-1} - S_{k-1}, with C the cumulative sum of p
    # and S that of l p_l
    C = np.concatenate(([0.0], np.cumsum(p)[:-1]))
    S = np.concatenate(([0.0], np.cumsum(k * p)[:-1]))
    return -2.0 * np.pi * (k * C - S)


def multisine(
    rng: np.random.Generator | None,
    *,
    fs: float,
    period: int,
    f_min: float,
    f_max: float,
    phases: str = "random",
    amplitude_spectrum: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
    rms: float = 1.0,
) -> Multisine:
    """One period of a multisine with power on the DFT lines in [f_min, f_max].

    The signal is ``x[n] = sum_k A_k cos(2 pi k n / period + phi_k)`` over the
    excited lines, scaled to the requested RMS; its DFT over one period is
    ``A_k exp(j phi_k)`` (times a common factor) on the excited lines and
    exactly zero elsewhere (to rounding).

    Parameters
    ----------
    rng : numpy.random.Generator or None
        Source of the random phases; unused (may be None) for Schroeder phases.
    fs : float
        Sampling frequency [Hz].
    period : int
        Samples per period (>= 4); the line spacing is ``fs / period`` [Hz].
    f_min, f_max : float
        Band [Hz]; lines with ``f_min <= k fs / period <= f_max`` are excited,
        except DC and the Nyquist line. ``f_max <= fs / 2``.
    phases : {"random", "schroeder"}
        ``"random"``: independent, uniform in [0, 2 pi). ``"schroeder"``:
        ``phi_k = -k (k - 1) pi / F`` for a flat spectrum of F lines (the
        general Schroeder formula otherwise): crest factor about 1.7-1.9
        with ~100 lines, against about 3.1 on average (2.8-3.5) for random
        phases.
    amplitude_spectrum : array of shape (n_lines,) or callable, optional
        Relative amplitude of each excited line, or a function of
        ``freq_hz`` returning them; flat when omitted. Values > 0.
    rms : float
        RMS of the signal (its unit is the signal's, e.g. N).

    Returns
    -------
    Multisine
    """
    fs = positive(fs, "fs")
    period = integer(period, "period", 4)
    f_min, f_max = _band(f_min, f_max, fs)
    rms = positive(rms, "rms")
    if phases not in PHASES:
        raise CalibInputError(f"phases: expected one of {', '.join(PHASES)}, got {phases!r}")
    lines = _lines_in_band(f_min, f_max, fs, period)
    if lines.size == 0:
        raise CalibInputError(
            f"f_min, f_max: no DFT line of spacing {fs / period:g} Hz in "
            f"[{f_min:g}, {f_max:g}] Hz; widen the band or lengthen the period"
        )
    freq_hz = lines * fs / period
    amp = _amplitudes(amplitude_spectrum, freq_hz)
    if phases == "random":
        phi = _generator(rng).uniform(0.0, 2.0 * np.pi, size=lines.size)
    else:
        phi = _schroeder_phases(amp)
    X = np.zeros(period // 2 + 1, dtype=complex)
    X[lines] = amp * np.exp(1j * phi)
    x = np.fft.irfft(X, n=period)
    x *= rms / np.sqrt(np.mean(x**2))
    return Multisine(signal=x, lines=lines, freq_hz=freq_hz, fs=fs, period=period)


def periodic_random(
    rng: np.random.Generator,
    *,
    fs: float,
    period: int,
    f_min: float,
    f_max: float,
    n_periods: int,
    n_realizations: int,
    rms: float = 1.0,
) -> np.ndarray:
    """Periodic random excitation: independent random-phase multisines, each repeated.

    Parameters
    ----------
    rng : numpy.random.Generator
    fs : float
        Sampling frequency [Hz].
    period : int
        Samples per period.
    f_min, f_max : float
        Excited band [Hz] (see :func:`multisine`).
    n_periods : int
        Periods per realization (include the ones the analysis will skip).
    n_realizations : int
        Independent phase realizations.
    rms : float
        RMS of each realization.

    Returns
    -------
    array, shape (n_realizations, n_periods * period)
        Row m is realization m, flat amplitude on the same lines, its own
        random phases.
    """
    _generator(rng)
    n_periods = integer(n_periods, "n_periods", 1)
    n_realizations = integer(n_realizations, "n_realizations", 1)
    return np.stack(
        [
            multisine(
                rng, fs=fs, period=period, f_min=f_min, f_max=f_max, phases="random", rms=rms
            ).tile(n_periods)
            for _ in range(n_realizations)
        ]
    )


def band_limited_random(
    rng: np.random.Generator,
    *,
    fs: float,
    n_samples: int,
    f_min: float,
    f_max: float,
    rms: float = 1.0,
) -> np.ndarray:
    """Gaussian random noise with a flat spectrum in [f_min, f_max] (FFT mask).

    White Gaussian noise is transformed, every bin outside the band (and DC
    and Nyquist) is set to zero, and the result is transformed back and
    scaled to the requested RMS. Over the whole record the signal is exactly
    band-limited; segments of it (Welch) leak slightly at the band edges.
    It is not periodic within the record: use it with Welch averaging
    (:func:`calib.frf.estimate.estimate_frf` with ``period=None``).

    Parameters
    ----------
    rng : numpy.random.Generator
    fs : float
        Sampling frequency [Hz].
    n_samples : int
        Record length.
    f_min, f_max : float
        Band [Hz], ``f_max <= fs / 2``.
    rms : float
        RMS of the record.

    Returns
    -------
    array, shape (n_samples,)
    """
    _generator(rng)
    fs = positive(fs, "fs")
    n = integer(n_samples, "n_samples", 4)
    f_min, f_max = _band(f_min, f_max, fs)
    rms = positive(rms, "rms")
    lines = _lines_in_band(f_min, f_max, fs, n)
    if lines.size == 0:
        raise CalibInputError(
            f"f_min, f_max: no frequency bin of spacing {fs / n:g} Hz in "
            f"[{f_min:g}, {f_max:g}] Hz; widen the band or lengthen the record"
        )
    X = np.zeros(n // 2 + 1, dtype=complex)
    X[lines] = rng.standard_normal(lines.size) + 1j * rng.standard_normal(lines.size)
    x = np.fft.irfft(X, n=n)
    return x * (rms / np.sqrt(np.mean(x**2)))


def transient_periods(sigma_min: float, period_s: float, tol: float = 1e-6) -> int:
    """Number of periods to discard before the response is periodic to ``tol``.

    The smallest integer ``n >= 0`` with ``exp(-sigma_min n period_s) < tol``,
    i.e. ``n = floor(-ln(tol) / (sigma_min period_s)) + 1``: the slowest free
    decay ``exp(-sigma_min t)`` has fallen below ``tol`` of its start.

    Parameters
    ----------
    sigma_min : float
        Slowest modal decay rate ``min_r zeta_r omega_r`` [1/s], > 0.
    period_s : float
        Duration of one period [s], > 0.
    tol : float
        Relative amplitude of the transient left, 0 < tol < 1.

    Returns
    -------
    int
    """
    sigma_min = positive(sigma_min, "sigma_min")
    period_s = positive(period_s, "period_s")
    tol = positive(tol, "tol")
    if tol >= 1:
        raise CalibInputError(f"tol: expected 0 < tol < 1, got {tol}")
    return math.floor(-math.log(tol) / (sigma_min * period_s)) + 1


@dataclass(frozen=True)
class PeriodicSettings:
    """Period and transient settings of a periodic test.

    Unpacks as ``period, skip_periods = settings``.

    Attributes
    ----------
    period : int
        Samples per period.
    skip_periods : int
        Leading periods to discard (transient).
    fs : float
        Sampling frequency [Hz].
    n_lines : int
        DFT lines in the excited band (DC and Nyquist excluded).
    """

    period: int
    skip_periods: int
    fs: float
    n_lines: int

    def __post_init__(self) -> None:
        integer(self.period, "period", 2)
        integer(self.skip_periods, "skip_periods", 0)
        positive(self.fs, "fs")
        integer(self.n_lines, "n_lines", 1)

    @property
    def resolution_hz(self) -> float:
        """Line spacing ``fs / period`` [Hz]."""
        return self.fs / self.period

    @property
    def period_s(self) -> float:
        """Duration of one period [s]."""
        return self.period / self.fs

    def __iter__(self) -> Iterator[int]:
        return iter((self.period, self.skip_periods))


def choose_periodic_settings(
    f_min: float,
    f_max: float,
    fs: float,
    *,
    sigma_min: float,
    resolution_hz: float | None = None,
    tol: float = 1e-6,
) -> PeriodicSettings:
    """Period length and skipped periods for a periodic (multisine) test.

    Criteria:

    - resolution: with ``resolution_hz`` given, ``period = round(fs /
      resolution_hz)``. Otherwise the line spacing is chosen so that the
      3 dB (half-power) bandwidth of the slowest-decaying mode,
      ``2 zeta f_n = sigma_min / pi`` [Hz], is at least 3 line spacings:
      ``period = ceil(3 pi fs / sigma_min)``;
    - transient: ``skip_periods = transient_periods(sigma_min, period / fs,
      tol)``, the smallest n with ``exp(-sigma_min n period / fs) < tol``.

    Parameters
    ----------
    f_min, f_max : float
        Excited band [Hz], ``f_max <= fs / 2``.
    fs : float
        Sampling frequency [Hz].
    sigma_min : float
        Slowest modal decay rate ``min_r zeta_r omega_r`` [1/s].
    resolution_hz : float, optional
        Wanted line spacing [Hz].
    tol : float
        Transient amplitude left, relative (0 < tol < 1).

    Returns
    -------
    PeriodicSettings
        Unpacks as ``(period, skip_periods)``.
    """
    fs = positive(fs, "fs")
    f_min, f_max = _band(f_min, f_max, fs)
    sigma_min = positive(sigma_min, "sigma_min")
    if resolution_hz is None:
        period = math.ceil(3.0 * math.pi * fs / sigma_min)
    else:
        period = round(fs / positive(resolution_hz, "resolution_hz"))
        if period < 2:
            raise CalibInputError(
                f"resolution_hz: expected at most fs / 2 = {fs / 2} Hz, got {resolution_hz}"
            )
    n_lines = _lines_in_band(f_min, f_max, fs, period).size
    if n_lines == 0:
        raise CalibInputError(
            f"resolution_hz: no line of spacing {fs / period:g} Hz in [{f_min:g}, {f_max:g}] Hz"
        )
    skip = transient_periods(sigma_min, period / fs, tol)
    return PeriodicSettings(period=period, skip_periods=skip, fs=fs, n_lines=n_lines)
