"""Several postures in one vibrational decomposition: stacking, and the expected estimate.

Stacking postures (:func:`stack_postures`) estimates one spectrum per
parameter for all of them, while the true parameter vibration differs from
posture to posture. The estimate then equals, up to noise, the
matrix-weighted average of the per-posture truths (docs/design.md, "Validation
against truth"), :func:`matrix_weighted_truth`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.static.linalg import column_norms

from .loaded import line_jacobians
from .solver import (
    ScaledPinv,
    line_batches,
    line_weights,
    mean_gram_root,
    per_line_svd,
    rank_rtol,
    real_matrix,
    spectra_matrix,
)

__all__ = ["WeightedTruth", "matrix_weighted_truth", "stack_postures"]


@dataclass(frozen=True, eq=False)
class WeightedTruth:
    """What a stacked decomposition must find when each posture has its own truth.

    Attributes
    ----------
    spectra : complex array, shape (n_params, n_freq)
        ``(sum_p X_p^T W_p X_p)^+ sum_p X_p^T W_p X_p delta_p`` per line [SI / N]
        (pseudo-inverse in the same column-scaled coordinates as
        :func:`calib.vibration.decompose.decompose`, so redundant parameters
        match too).
    mean : complex array, shape (n_params, n_freq)
        Plain mean of the per-posture truths.
    spread : array, shape (n_params, n_freq)
        ``sqrt(mean_p |delta_p - mean|^2)``: how much the truth differs between
        postures, to report beside the estimate.
    n_postures : int
        Number of postures.
    """

    spectra: np.ndarray
    mean: np.ndarray
    spread: np.ndarray
    n_postures: int


def _posture_weights(weights, rows: Sequence[int], n_freq: int) -> list | None:
    if weights is None:
        return None
    if len(weights) != len(rows):
        raise CalibInputError(
            f"weights: expected one entry (or None) per posture ({len(rows)}), got {len(weights)}"
        )
    return [
        None if w is None else line_weights(w, r, n_freq, f"weights[{p}]")
        for p, (w, r) in enumerate(zip(weights, rows, strict=True))
    ]


def _stack_weights(ws: list | None, rows: Sequence[int], n_freq: int) -> np.ndarray | None:
    if ws is None or all(w is None for w in ws):
        return None
    full = [np.ones(r) if w is None else w for w, r in zip(ws, rows, strict=True)]
    if all(w.ndim == 1 for w in full):
        return np.concatenate(full)
    return np.concatenate(
        [w if w.ndim == 2 else np.repeat(w[:, None], n_freq, axis=1) for w in full]
    )


def _posture_jacobians(jacobians) -> list[np.ndarray]:
    if len(jacobians) == 0:
        raise CalibInputError("jacobians: expected at least one posture")
    Xs = [real_matrix(X, f"jacobians[{p}]") for p, X in enumerate(jacobians)]
    m = Xs[0].shape[1]
    for p, X in enumerate(Xs):
        if X.shape[1] != m:
            raise CalibInputError(
                f"jacobians[{p}]: {X.shape[1]} parameter columns, expected {m} like posture 0"
            )
    return Xs


def stack_postures(
    jacobians: Sequence[np.ndarray],
    spectra: Sequence[np.ndarray],
    weights: Sequence[np.ndarray | None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Concatenate several postures into one decomposition problem.

    Parameters
    ----------
    jacobians : sequence of arrays, shape (rows_p, n_params)
        Per-posture Jacobians [m per SI parameter unit], same parameter columns.
    spectra : sequence of complex arrays, shape (rows_p, n_freq)
        Per-posture receptances [m/N] on a common frequency grid.
    weights : sequence of (None or array of shape (rows_p,) or (rows_p, n_freq)), optional
        Per-posture weights; ``None`` entries mean weight 1.

    Returns
    -------
    jacobian : array, shape (sum rows_p, n_params)
        The Jacobians one above the other [m per SI parameter unit].
    spectra : complex array, shape (sum rows_p, n_freq)
        The receptances one above the other [m/N].
    weights : array, shape (sum rows_p,) or (sum rows_p, n_freq), or None
        Per-row weights when all given weights are per row, else per row and line.

    Examples
    --------
    >>> X, Y, W = stack_postures(Xs, Ys, Ws)  # doctest: +SKIP
    >>> dec = decompose(X, Y, weights=W, names=names)  # doctest: +SKIP
    """
    Xs = _posture_jacobians(jacobians)
    if len(spectra) != len(Xs):
        raise CalibInputError(
            f"spectra: expected one array per posture ({len(Xs)}), got {len(spectra)}"
        )
    Ys = [
        spectra_matrix(Y, f"spectra[{p}]", X.shape[0])
        for p, (X, Y) in enumerate(zip(Xs, spectra, strict=True))
    ]
    F = Ys[0].shape[1]
    for p, Y in enumerate(Ys):
        if Y.shape[1] != F:
            raise CalibInputError(f"spectra[{p}]: {Y.shape[1]} lines, expected {F} like posture 0")
    rows = [X.shape[0] for X in Xs]
    W = _stack_weights(_posture_weights(weights, rows, F), rows, F)
    return np.concatenate(Xs), np.concatenate(Ys), W


def matrix_weighted_truth(
    jacobians: Sequence[np.ndarray],
    truths: Sequence[np.ndarray],
    weights: Sequence[np.ndarray | None] | None = None,
    *,
    rtol: float = 1e-8,
    tilts: Sequence[np.ndarray] | None = None,
    freq_hz: np.ndarray | None = None,
) -> WeightedTruth:
    """The stacked estimate's expectation when each posture has its own truth.

    With ``Y_p = X_p delta_p(w)`` at posture ``p``, the stacked least-squares
    solution is ``(sum_p X_p^T W_p X_p)^+ sum_p X_p^T W_p X_p delta_p`` at every
    line (docs/design.md, "Validation against truth"); a noisy :func:`decompose` of
    the stacked postures must equal it within its standard errors.

    Parameters
    ----------
    jacobians : sequence of arrays, shape (rows_p, n_params)
        Per-posture Jacobians [m per SI parameter unit].
    truths : sequence of complex arrays, shape (n_params, n_freq)
        True parameter spectra at each posture [SI / N].
    weights : sequence of (None or array of shape (rows_p,) or (rows_p, n_freq)), optional
        As for :func:`stack_postures`.
    rtol : float
        Rank threshold, as in :func:`calib.vibration.decompose.decompose` (same scaled
        pseudo-inverse).
    tilts : sequence of arrays, shape (rows_p, n_params), optional
        Per-posture gravity-tilt terms (:func:`calib.vibration.loaded.gravity_tilt`):
        ``X_p`` of line ``f`` is then ``X_p + tilt_p / (2 pi f)^2``, as in
        :func:`calib.vibration.decompose.decompose`.
    freq_hz : array, shape (n_freq,), optional
        The lines [Hz]; required with ``tilts``.

    Returns
    -------
    WeightedTruth
    """
    Xs = _posture_jacobians(jacobians)
    m = Xs[0].shape[1]
    if len(truths) != len(Xs):
        raise CalibInputError(
            f"truths: expected one array per posture ({len(Xs)}), got {len(truths)}"
        )
    T: list[np.ndarray] = []
    for p, t in enumerate(truths):
        a = np.asarray(t).astype(complex)
        if a.ndim != 2 or a.shape[0] != m or (T and a.shape != T[0].shape):
            want = f"({m}, n_freq)" if not T else str(T[0].shape)
            raise CalibInputError(f"truths[{p}]: expected shape {want}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise CalibInputError(f"truths[{p}]: expected finite values")
        T.append(a)
    F = T[0].shape[1]
    rtol = rank_rtol(rtol)
    rows = [X.shape[0] for X in Xs]
    ws = _posture_weights(weights, rows, F)
    W = _stack_weights(ws, rows, F)
    X = np.concatenate(Xs)
    n = X.shape[0]
    Wf = np.ones((n, 1)) if W is None else (W[:, None] if W.ndim == 1 else W)
    Xl = None  # per-line Jacobians with the gravity tilt
    if tilts is not None:
        if freq_hz is None or len(tilts) != len(Xs):
            raise CalibInputError("tilts: one per posture, with freq_hz")
        Tl = np.concatenate([real_matrix(t, f"tilts[{p}]") for p, t in enumerate(tilts)])
        if Tl.shape != X.shape:
            raise CalibInputError(f"tilts: expected stacked shape {X.shape}, got {Tl.shape}")
        Xl = line_jacobians(X, Tl, np.asarray(freq_hz, dtype=float))
        if Xl.shape[0] != F:
            raise CalibInputError(f"freq_hz: expected {F} lines like the truths")
    # right-hand side sum_p X_p^T W_p X_p delta_p, posture by posture
    b = np.zeros((m, F), complex)
    start = 0
    for Xp, t, r in zip(Xs, T, rows, strict=True):
        w = Wf[start : start + r]
        if Xl is None:
            b += Xp.T @ (w * (Xp @ t))
        else:
            Xpl = Xl[:, start : start + r]  # (F, r, m)
            y = np.einsum("frk,kf->rf", Xpl, t) * w
            b += np.einsum("frm,rf->mf", Xpl, y)
        start += r
    w_rep = np.ones(n) if W is None else (W if W.ndim == 1 else W.mean(axis=1))
    Xr = X * np.sqrt(w_rep)[:, None] if Xl is None else mean_gram_root(Xl, Wf)
    D = column_norms(Xr)
    if Xl is not None:
        spectra = np.empty((m, F), complex)
        sw = np.sqrt(np.broadcast_to(Wf, (n, F)))
        for sl in line_batches(F, n, m):
            _, inv_s, Vt = per_line_svd(Xl[sl], sw[:, sl], D, rtol)
            spectra[:, sl] = ScaledPinv(Vt, inv_s, D).apply_normal(b[:, sl])
    elif W is None or W.ndim == 1:
        _, s, Vt = np.linalg.svd(Xr / D, full_matrices=False)
        k = int(np.count_nonzero(s > rtol * s[0])) if s[0] > 0 else 0
        spectra = ScaledPinv(Vt[:k], 1.0 / s[:k], D).apply_normal(b)
    else:
        spectra = np.empty((m, F), complex)
        for sl in line_batches(F, n, m):
            _, inv_s, Vt = per_line_svd(X, np.sqrt(W[:, sl]), D, rtol)
            spectra[:, sl] = ScaledPinv(Vt, inv_s, D).apply_normal(b[:, sl])
    stack = np.stack(T)
    mean = stack.mean(axis=0)
    spread = np.sqrt(np.mean(np.abs(stack - mean) ** 2, axis=0))
    return WeightedTruth(spectra, mean, spread, len(T))
