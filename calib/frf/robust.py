"""FRF, noise and nonlinear distortion from several multisine realizations (robust method).

Pintelon and Schoukens' robust method: M independent random-phase
realizations of P periods each give the FRF averaged over realizations,
its noise variance from the scatter over periods, and its total variance
(noise + stochastic nonlinear distortion) from the scatter over
realizations (:func:`estimate_frf_realizations`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer, positive, real_samples

from .arrays import line_indices, scatter_lines
from .averaging import (
    EXCITED_REL_POWER,
    density_scale,
    excited_lines,
    frf_from_spectra,
    periodic_blocks,
)
from .estimate import ROBUST, FRFEstimate

__all__ = ["NoiseDistortion", "estimate_frf_realizations"]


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
        object.__setattr__(self, "lines", line_indices(self.lines, freq.size))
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
        integer(self.n_realizations, "n_realizations", 2)
        integer(self.n_periods, "n_periods", 2)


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
    fs = positive(fs, "fs")
    period = integer(period, "period", 2)
    skip = integer(skip_periods, "skip_periods", 0)
    f = real_samples(force, "force")
    y = real_samples(response, "response")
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
    F = periodic_blocks(f, period, skip, "force")  # (M, P, K)
    Y = periodic_blocks(y, period, skip, "response")  # (M, O, P, K)
    P = F.shape[1]
    if P < 2:
        raise CalibInputError(
            f"skip_periods: expected at least 2 periods left per realization, got {P}"
        )
    n_freq = period // 2 + 1
    scale = density_scale(fs, period, float(period))
    Gff = scale * np.mean(np.abs(F) ** 2, axis=(0, 1))
    Gyy = scale * np.mean(np.abs(Y) ** 2, axis=(0, 2))
    Gfy = scale * np.mean(np.conj(F)[:, None] * Y, axis=(0, 2))

    F_mean = F.mean(axis=1)  # (M, K)
    power = np.abs(F_mean) ** 2
    idx = excited_lines(Gff, lines, n_freq)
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
    _, coherence = frf_from_spectra(Gff[idx], Gyy[:, idx], Gfy[:, idx], "H1")

    freq_hz = np.arange(n_freq) * fs / period
    frf = FRFEstimate(
        freq_hz=freq_hz,
        H=scatter_lines(H, idx, n_freq),
        coherence=scatter_lines(coherence, idx, n_freq),
        n_averages=M * P,
        estimator=ROBUST,
        Gff=Gff,
        Gyy=Gyy,
        Gfy=Gfy,
        lines=idx,
    )
    noise = NoiseDistortion(
        freq_hz=freq_hz,
        lines=idx,
        var_noise=scatter_lines(var_noise, idx, n_freq),
        var_total=scatter_lines(var_total, idx, n_freq),
        var_distortion=scatter_lines(var_dist, idx, n_freq),
        n_realizations=M,
        n_periods=P,
    )
    return frf, noise
