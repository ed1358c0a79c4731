"""Vibrational decomposition: parameter FRFs from end-effector FRFs (thesis 3.3.2).

The vibrational calibration linearizes the kinematic model about the static
estimate: small vibrations ``{Y}`` of the measured coordinates are
``{Y} = [X] {beta}`` (eq. 3.2) with the static Jacobian ``[X]``, which does
not depend on frequency, and the parameter vibration spectra follow from
``{beta} = ([X]^T [X])^-1 [X]^T {Y}`` (eq. 3.3), "applied separately to both
the real and the imaginary portions of the EECF vibrational data at each
spectral line". With a real Jacobian this is one complex least-squares solve
per line, and with weights that are the same at every line (or none) one
factorization of the Jacobian serves all lines at once.

Units. The Jacobian is in metres of measured coordinate per SI unit of
parameter (m/m, m/rad) and the spectra are receptances [m/N], so the
parameter spectra come out in SI units of the parameter per newton [m/N,
rad/N]. :func:`calib.kinematics.jacobian.site_jacobian` gives that Jacobian for
any sites and postures, and :func:`measured_site_jacobian` the rows of a
calibration problem's measured positions (:attr:`CalibrationResult.X` is
weighted, so not this).
Inertance FRFs [(m/s^2)/N], what the accelerometers give, become receptances
with :func:`receptance_from_inertance`.

Redundancy. The thesis (section 3.4, Figure 3.13) saw the estimate of ``a2``
grow by three orders of magnitude when the redundant ``theta01`` was added.
:func:`decompose` therefore analyses the column-scaled weighted Jacobian
(:func:`calib.static.identifiability.analyze`) *before* solving, solves with the
pseudo-inverse on the identifiable subspace (minimum norm in column-scaled
coordinates, so redundant parameters share what they cannot separate instead
of blowing up), gives them no standard error, and reports the spectra of the
identifiable combinations of each redundant group. A selection that is
merely ill-conditioned is full rank: its estimates are valid but have large
standard errors; ``identifiability.condition_number`` says how ill.

Several postures. Stacking postures (:func:`stack_postures`) estimates one
spectrum per parameter for all of them, while the true parameter vibration
differs from posture to posture. The estimate then equals, up to noise, the
matrix-weighted average of the per-posture truths (DESIGN.md, "Validation
against truth"), :func:`matrix_weighted_truth`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.frf.estimate import inertance_to_receptance
from calib.static.identifiability import (
    PROJECTOR_TOL,
    IdentifiabilityReport,
    analyze,
    format_combination,
)
from calib.static.linalg import column_norms
from calib.static.residuals import Problem

__all__ = [
    "CombinationSpectrum",
    "Decomposition",
    "WeightedTruth",
    "decompose",
    "matrix_weighted_truth",
    "measured_site_jacobian",
    "receptance_from_inertance",
    "stack_postures",
]

#: target number of float64 elements of one batch of per-line weighted Jacobians
_BATCH_ELEMENTS = 2_000_000


# ---------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class CombinationSpectrum:
    """Spectrum of one identifiable combination of a redundant group.

    Attributes
    ----------
    names : tuple of str
        Members of the redundant group.
    coefficients : array, shape (len(names),)
        The :attr:`calib.static.identifiability.RedundantGroup.combinations` row: the
        combination ``sum_j c_j p_j`` on values in the model file's units
        (SI when no ``unit_factors`` were given), leading coefficient 1.
    coefficients_si : array, shape (len(names),)
        The same combination on SI values, scaled to keep the leading
        coefficient 1: ``coefficients * f_lead / f`` with ``f`` the SI value
        per file-unit value of each member.
    label : str
        The combination in words, on file-unit values (e.g. ``"a2 + 15.75 theta01"``).
    spectrum : complex array, shape (n_freq,)
        ``coefficients_si @ spectra[members]`` [SI unit of the leading member / N];
        unchanged by the choice of file units.
    std : array, shape (n_freq,)
        Its standard error (same unit), exact because the combination is
        identifiable; NaN at lines where it is not (weights vanish there) or
        where there is no residual scatter to estimate it from.
    """

    names: tuple[str, ...]
    coefficients: np.ndarray
    coefficients_si: np.ndarray
    label: str
    spectrum: np.ndarray
    std: np.ndarray


@dataclass(frozen=True, eq=False)
class Decomposition:
    """Parameter FRFs synthesized from the FRFs of the measured coordinates.

    Attributes
    ----------
    names : tuple of str, length n_params
    spectra : complex array, shape (n_params, n_freq)
        Parameter spectra [SI unit of the parameter per N: m/N, rad/N]. For
        redundant parameters the minimum-norm solution in column-scaled
        coordinates: only their :attr:`combinations` mean anything.
    std : array, shape (n_params, n_freq)
        Standard error of each complex estimate, ``sqrt(E|beta_hat - beta|^2)``
        [same unit]: ``sqrt(diag((X^T W X)^+)) s_f`` with the per-line residual
        scale :attr:`scale`. For circular complex noise the real and the
        imaginary part each have ``std / sqrt(2)``. NaN for parameters that are
        not identifiable (at that line) and where ``dof == 0``.
    residual : complex array, shape (n_rows, n_freq)
        ``spectra_in - X @ spectra`` [m/N], unweighted; NaN where the input was
        not finite (allowed only at zero weight).
    explained : array, shape (n_freq,)
        ``1 - sum w |r|^2 / sum w |y|^2``: the share of the (weighted) measured
        vibration the parameters account for; NaN where the data are zero.
    scale : array, shape (n_freq,)
        Residual scale ``s_f = sqrt(sum w |r|^2 / dof)`` [m/N x sqrt(weight)];
        estimates ``sqrt(E|e|^2)`` of the noise of a unit-weight row.
    rank : array of int, shape (n_freq,)
        Numerical rank of the weighted, column-scaled Jacobian at each line.
    dof : array of int, shape (n_freq,)
        Rows with nonzero weight minus ``rank``.
    identifiable : array of bool, shape (n_params,)
        From :attr:`identifiability` (before the solve).
    identifiability : IdentifiabilityReport
        Of the column-scaled weighted Jacobian; with weights that vary per line,
        of the Jacobian weighted by each row's mean weight over the lines (its
        normal matrix is the mean of the per-line normal matrices).
    combinations : tuple of CombinationSpectrum
        One per identifiable combination of each redundant group.
    unit_factors : array, shape (n_params,)
        SI value per file-unit value used for the combinations (ones by default).
    """

    names: tuple[str, ...]
    spectra: np.ndarray
    std: np.ndarray
    residual: np.ndarray
    explained: np.ndarray
    scale: np.ndarray
    rank: np.ndarray
    dof: np.ndarray
    identifiable: np.ndarray
    identifiability: IdentifiabilityReport
    combinations: tuple[CombinationSpectrum, ...]
    unit_factors: np.ndarray

    @property
    def n_params(self) -> int:
        return len(self.names)

    @property
    def n_freq(self) -> int:
        return self.spectra.shape[1]

    def index(self, name: str) -> int:
        """Row of parameter ``name`` in :attr:`spectra`."""
        try:
            return self.names.index(name)
        except ValueError:
            raise CalibInputError(
                f"parameter {name!r}: not in the decomposition ({', '.join(self.names)})"
            ) from None

    def spectrum(self, name: str) -> np.ndarray:
        """Spectrum of one parameter, shape (n_freq,) [SI unit / N]."""
        return self.spectra[self.index(name)]

    def z_scores(self, truth: np.ndarray) -> np.ndarray:
        """``(spectra - truth) / std``, complex, shape (n_params, n_freq).

        For a correct estimator and circular noise ``E|z|^2 = 1``, so the real
        and imaginary parts of ``sqrt(2) z`` are each about N(0, 1).
        """
        t = np.asarray(truth)
        if t.shape != self.spectra.shape:
            raise CalibInputError(
                f"truth: expected shape {self.spectra.shape} like the spectra, got {t.shape}"
            )
        return (self.spectra - t) / self.std


@dataclass(frozen=True, eq=False)
class WeightedTruth:
    """What a stacked decomposition must find when each posture has its own truth.

    Attributes
    ----------
    spectra : complex array, shape (n_params, n_freq)
        ``(sum_p X_p^T W_p X_p)^+ sum_p X_p^T W_p X_p delta_p`` per line [SI / N]
        (pseudo-inverse in the same column-scaled coordinates as
        :func:`decompose`, so redundant parameters match too).
    mean : complex array, shape (n_params, n_freq)
        Plain mean of the per-posture truths.
    spread : array, shape (n_params, n_freq)
        ``sqrt(mean_p |delta_p - mean|^2)``: how much the truth differs between
        postures, to report beside the estimate.
    n_postures : int
    """

    spectra: np.ndarray
    mean: np.ndarray
    spread: np.ndarray
    n_postures: int


# ---------------------------------------------------------------- validation


def _real_matrix(a, name: str) -> np.ndarray:
    arr = np.asarray(a)
    if np.iscomplexobj(arr):
        raise CalibInputError(f"{name}: expected a real matrix, got complex values")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise CalibInputError(f"{name}: expected shape (n_rows, n_params), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CalibInputError(f"{name}: expected finite values, found NaN or inf")
    return arr


def _spectra_matrix(a, name: str, n_rows: int) -> np.ndarray:
    try:
        arr = np.asarray(a).astype(complex)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of (complex) numbers") from None
    if arr.ndim != 2 or arr.shape[0] != n_rows or arr.shape[1] == 0:
        raise CalibInputError(
            f"{name}: expected shape ({n_rows}, n_freq), one row per Jacobian row, got {arr.shape}"
        )
    return arr


def _weights(weights, n_rows: int, n_freq: int, name: str = "weights") -> np.ndarray | None:
    if weights is None:
        return None
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if w.shape not in ((n_rows,), (n_rows, n_freq)):
        raise CalibInputError(
            f"{name}: expected shape ({n_rows},) or ({n_rows}, {n_freq}), got {w.shape}"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise CalibInputError(f"{name}: expected finite values >= 0 (e.g. coherence)")
    return w


def _clean_spectra(Y: np.ndarray, W: np.ndarray, name: str) -> np.ndarray:
    """Zero the non-finite entries of ``Y``; they are allowed only at zero weight."""
    bad = ~np.isfinite(Y)
    if not bad.any():
        return Y
    if np.any(bad & (W > 0)):
        i, f = np.argwhere(bad & (W > 0))[0]
        raise CalibInputError(
            f"{name}: NaN or inf at row {i}, line {f} with nonzero weight (receptance from "
            "inertance is NaN at 0 Hz: drop that line or give it zero weight)"
        )
    return np.where(bad, 0.0, Y)


def _names(names, m: int) -> tuple[str, ...]:
    if names is None:
        return tuple(f"p{j + 1}" for j in range(m))
    out = tuple(str(n) for n in names)
    if len(out) != m:
        raise CalibInputError(f"names: expected one per Jacobian column ({m}), got {len(out)}")
    if len(set(out)) != m:
        raise CalibInputError("names: expected distinct parameter names")
    return out


def _unit_factors(unit_factors, m: int) -> np.ndarray:
    if unit_factors is None:
        return np.ones(m)
    f = np.asarray(unit_factors, dtype=float)
    if f.shape != (m,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise CalibInputError(
            f"unit_factors: expected {m} finite values > 0 (SI value per file-unit value)"
        )
    return f


def _rtol(rtol) -> float:
    r = float(rtol)
    if not (0.0 < r < 1.0):
        raise CalibInputError(f"rtol: expected a value in (0, 1), got {rtol!r}")
    return r


# ---------------------------------------------------------------- solver core


@dataclass(frozen=True, eq=False)
class _Pinv:
    """Kept right singular vectors of weighted, column-scaled Jacobians.

    ``G^+ = D^-1 V S^-2 V^T D^-1`` with ``G = X^T W X``; one set (``Vt`` of
    shape (k, m)) or one per line (shape (F, k, m), ``inv_s`` zero where not kept).
    """

    Vt: np.ndarray
    inv_s: np.ndarray
    D: np.ndarray

    def apply_normal(self, b: np.ndarray) -> np.ndarray:
        """``G^+ b`` for ``b`` of shape (m, F)."""
        bs = b / self.D[:, None]
        if self.Vt.ndim == 2:
            t = (self.Vt @ bs) * (self.inv_s**2)[:, None]
            return (self.Vt.T @ t) / self.D[:, None]
        t = np.einsum("fkm,mf->fk", self.Vt, bs) * self.inv_s**2
        return np.einsum("fkm,fk->mf", self.Vt, t) / self.D[:, None]

    def quad(self, A: np.ndarray) -> np.ndarray:
        """``diag(A G^+ A^T)`` for rows ``A`` (q, m): shape (q,) or (q, F)."""
        As = A / self.D
        if self.Vt.ndim == 2:
            return np.sum((As @ self.Vt.T * self.inv_s) ** 2, axis=1)
        t = np.einsum("fkm,qm->qfk", self.Vt, As) * self.inv_s
        return np.sum(t**2, axis=2)

    def estimable(self, A: np.ndarray) -> np.ndarray:
        """Whether each row of ``A`` (in SI) lies in the row space: (q,) or (q, F)."""
        As = A / self.D
        As = As / np.maximum(np.linalg.norm(As, axis=1, keepdims=True), 1e-300)
        kept = (self.inv_s > 0).astype(float)
        if self.Vt.ndim == 2:
            inside = np.sum((As @ self.Vt.T * kept) ** 2, axis=1)
        else:
            inside = np.sum((np.einsum("fkm,qm->qfk", self.Vt, As) * kept) ** 2, axis=2)
        return 1.0 - inside < PROJECTOR_TOL


def _batches(n_freq: int, n_rows: int, m: int):
    size = max(1, _BATCH_ELEMENTS // max(1, n_rows * m))
    for start in range(0, n_freq, size):
        yield slice(start, min(n_freq, start + size))


def _per_line_svd(X: np.ndarray, sw: np.ndarray, D: np.ndarray, rtol: float):
    """Thin SVDs of ``diag(sw[:, f]) X D^-1`` for the lines of ``sw`` (n, F)."""
    Xs = sw.T[:, :, None] * (X / D)[None]
    U, s, Vt = np.linalg.svd(Xs, full_matrices=False)
    smax = s[:, :1]
    keep = (s > rtol * smax) & (smax > 0)
    inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    return U, inv_s, Vt


# ---------------------------------------------------------------- decomposition


def decompose(
    jacobian: np.ndarray,
    spectra: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    rtol: float = 1e-8,
    names: Sequence[str] | None = None,
    unit_factors: np.ndarray | None = None,
) -> Decomposition:
    """Parameter spectra by linear least squares at every spectral line (eq. 3.3).

    Solves ``min sum_i w_if |Y_if - sum_j X_ij beta_jf|^2`` for each line ``f``:
    the thesis' eq. 3.3 applied to the real and the imaginary parts alike.

    Parameters
    ----------
    jacobian : array, shape (n_rows, n_params)
        Unweighted Jacobian of the measured coordinates [m per SI unit of the
        parameter], e.g. from :func:`calib.kinematics.jacobian.site_jacobian`
        or :func:`measured_site_jacobian`.
    spectra : complex array, shape (n_rows, n_freq)
        Receptance FRFs of the measured coordinates [m/N], rows as in ``jacobian``.
        Non-finite values are allowed only where the weight is zero.
    weights : array, shape (n_rows,) or (n_rows, n_freq), optional
        Nonnegative weights per row, or per row and line (e.g. the coherence,
        as the thesis suggests). Inverse noise variances give exact standard
        errors; relative weights are fine because the scale is estimated.
    rtol : float
        Relative singular-value threshold for the numerical rank, as in
        :func:`calib.static.identifiability.analyze`.
    names : sequence of str, length n_params, optional
        Parameter names (default ``p1 .. pn``).
    unit_factors : array, shape (n_params,), optional
        SI value per file-unit value of each parameter (``model.unit_factors()``
        of the estimated ones). Only the coefficients and labels of the
        redundant groups' combinations, which
        :class:`~calib.static.identifiability.RedundantGroup` writes on file-unit
        values, depend on it; all spectra are SI.

    Returns
    -------
    Decomposition

    Notes
    -----
    Identifiability is analysed on the column-scaled weighted Jacobian before
    solving (with per-line weights, on the rows weighted by their mean weight).
    The solution is the pseudo-inverse one in column-scaled coordinates
    ``s_j = D_j beta_j`` (``D_j`` the column norms of that Jacobian, the same at
    every line), with singular values below ``rtol * s_max`` dropped: the
    minimum-norm solution for redundant parameters. With weights per row only
    one SVD serves all lines; with weights per line the lines are solved in
    batches of stacked SVDs.

    Standard errors come from the scatter of the residuals at each line,
    ``s_f^2 = sum_i w_if |r_if|^2 / (n_f - rank_f)`` with ``n_f`` the rows of
    nonzero weight, and ``std = sqrt(diag((X^T W X)^+)) s_f``.
    """
    X = _real_matrix(jacobian, "jacobian")
    n, m = X.shape
    Y = _spectra_matrix(spectra, "spectra", n)
    F = Y.shape[1]
    W = _weights(weights, n, F)
    rtol = _rtol(rtol)
    names_t = _names(names, m)
    f = _unit_factors(unit_factors, m)
    W_full = np.ones((n, 1)) if W is None else (W[:, None] if W.ndim == 1 else W)
    Y = _clean_spectra(Y, np.broadcast_to(W_full, Y.shape), "spectra")
    per_line = W is not None and W.ndim == 2

    # identifiability before the solve
    w_rep = np.ones(n) if W is None else (W if W.ndim == 1 else W.mean(axis=1))
    Xr = X * np.sqrt(w_rep)[:, None]
    report = analyze(Xr, names_t, unit_factors=f, rtol=rtol)
    D = column_norms(Xr)
    A, groups = _combination_rows(report, f)

    if not per_line:
        sw = np.sqrt(w_rep)
        U, s, Vt = np.linalg.svd(Xr / D, full_matrices=False)
        k = min(report.rank, len(s))
        pinv = _Pinv(Vt[:k], 1.0 / s[:k], D)
        beta = (pinv.Vt.T @ (pinv.inv_s[:, None] * (U[:, :k].T @ (sw[:, None] * Y)))) / D[:, None]
        cdiag = np.broadcast_to(pinv.quad(np.eye(m))[:, None], (m, F))
        ident = np.broadcast_to(report.identifiable[:, None], (m, F))
        rank = np.full(F, k)
        n_eff = np.full(F, int(np.count_nonzero(w_rep > 0)))
        cvar = np.broadcast_to(pinv.quad(A)[:, None], (len(A), F))
        cest = np.broadcast_to(pinv.estimable(A)[:, None], (len(A), F))
    else:
        sw_all = np.sqrt(W)
        beta = np.empty((m, F), complex)
        cdiag = np.empty((m, F))
        ident = np.empty((m, F), bool)
        rank = np.empty(F, int)
        cvar = np.empty((len(A), F))
        cest = np.empty((len(A), F), bool)
        eye = np.eye(m)
        for sl in _batches(F, n, m):
            U, inv_s, Vt = _per_line_svd(X, sw_all[:, sl], D, rtol)
            pinv = _Pinv(Vt, inv_s, D)
            proj = np.einsum("fnk,nf->fk", U, sw_all[:, sl] * Y[:, sl]) * inv_s
            beta[:, sl] = np.einsum("fkm,fk->mf", Vt, proj) / D[:, None]
            cdiag[:, sl] = pinv.quad(eye)
            ident[:, sl] = pinv.estimable(eye) & report.identifiable[:, None]
            rank[sl] = np.count_nonzero(inv_s > 0, axis=1)
            if len(A):
                cvar[:, sl] = pinv.quad(A)
                cest[:, sl] = pinv.estimable(A)
        n_eff = np.count_nonzero(W > 0, axis=0)

    residual = np.asarray(spectra, dtype=complex) - X @ beta
    r_clean = Y - X @ beta
    ssq = np.sum(W_full * np.abs(r_clean) ** 2, axis=0)
    ysq = np.sum(W_full * np.abs(Y) ** 2, axis=0)
    dof = n_eff - rank
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.where(dof > 0, ssq / np.maximum(dof, 1), np.nan)
        explained = np.where(ysq > 0, 1.0 - ssq / ysq, np.nan)
    std = np.where(ident, np.sqrt(cdiag * s2[None, :]), np.nan)

    combos = []
    for q, (members, coeffs, coeffs_si, label) in enumerate(groups):
        spec = A[q] @ beta
        cstd = np.where(cest[q], np.sqrt(cvar[q] * s2), np.nan)
        combos.append(CombinationSpectrum(members, coeffs, coeffs_si, label, spec, cstd))

    return Decomposition(
        names=names_t,
        spectra=beta,
        std=std,
        residual=residual,
        explained=explained,
        scale=np.sqrt(s2),
        rank=rank,
        dof=dof,
        identifiable=report.identifiable.copy(),
        identifiability=report,
        combinations=tuple(combos),
        unit_factors=f,
    )


def _combination_rows(report: IdentifiabilityReport, f: np.ndarray):
    """Rows ``A`` (q, m) on SI values of every identifiable combination, and their labels."""
    index = {name: j for j, name in enumerate(report.names)}
    rows, info = [], []
    for g in report.groups:
        members = [index[name] for name in g.names]
        for c in g.combinations:
            c = np.asarray(c, dtype=float)
            lead = members[int(np.flatnonzero(c)[0])]
            c_si = c * f[lead] / f[members]
            row = np.zeros(len(report.names))
            row[members] = c_si
            rows.append(row)
            info.append((g.names, c.copy(), c_si, format_combination(c, g.names)))
    A = np.array(rows) if rows else np.zeros((0, len(report.names)))
    return A, info


# ---------------------------------------------------------------- postures


def _posture_weights(weights, rows: Sequence[int], n_freq: int) -> list | None:
    if weights is None:
        return None
    if len(weights) != len(rows):
        raise CalibInputError(
            f"weights: expected one entry (or None) per posture ({len(rows)}), got {len(weights)}"
        )
    return [
        None if w is None else _weights(w, r, n_freq, f"weights[{p}]")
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
    Xs = [_real_matrix(X, f"jacobians[{p}]") for p, X in enumerate(jacobians)]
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
    spectra : complex array, shape (sum rows_p, n_freq)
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
        _spectra_matrix(Y, f"spectra[{p}]", X.shape[0])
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
) -> WeightedTruth:
    """The stacked estimate's expectation when each posture has its own truth.

    With ``Y_p = X_p delta_p(w)`` at posture ``p``, the stacked least-squares
    solution is ``(sum_p X_p^T W_p X_p)^+ sum_p X_p^T W_p X_p delta_p`` at every
    line (DESIGN.md, "Validation against truth"); a noisy :func:`decompose` of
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
        Rank threshold, as in :func:`decompose` (same scaled pseudo-inverse).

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
    T = []
    for p, t in enumerate(truths):
        a = np.asarray(t).astype(complex)
        if a.ndim != 2 or a.shape[0] != m or (T and a.shape != T[0].shape):
            want = f"({m}, n_freq)" if not T else str(T[0].shape)
            raise CalibInputError(f"truths[{p}]: expected shape {want}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise CalibInputError(f"truths[{p}]: expected finite values")
        T.append(a)
    F = T[0].shape[1]
    rtol = _rtol(rtol)
    rows = [X.shape[0] for X in Xs]
    ws = _posture_weights(weights, rows, F)
    W = _stack_weights(ws, rows, F)
    X = np.concatenate(Xs)
    n = X.shape[0]
    Wf = np.ones((n, 1)) if W is None else (W[:, None] if W.ndim == 1 else W)
    # right-hand side sum_p X_p^T W_p X_p delta_p, posture by posture
    b = np.zeros((m, F), complex)
    start = 0
    for Xp, t, r in zip(Xs, T, rows, strict=True):
        b += Xp.T @ (Wf[start : start + r] * (Xp @ t))
        start += r
    w_rep = np.ones(n) if W is None else (W if W.ndim == 1 else W.mean(axis=1))
    Xr = X * np.sqrt(w_rep)[:, None]
    D = column_norms(Xr)
    if W is None or W.ndim == 1:
        _, s, Vt = np.linalg.svd(Xr / D, full_matrices=False)
        k = int(np.count_nonzero(s > rtol * s[0])) if s[0] > 0 else 0
        spectra = _Pinv(Vt[:k], 1.0 / s[:k], D).apply_normal(b)
    else:
        spectra = np.empty((m, F), complex)
        for sl in _batches(F, n, m):
            _, inv_s, Vt = _per_line_svd(X, np.sqrt(W[:, sl]), D, rtol)
            spectra[:, sl] = _Pinv(Vt, inv_s, D).apply_normal(b[:, sl])
    stack = np.stack(T)
    mean = stack.mean(axis=0)
    spread = np.sqrt(np.mean(np.abs(stack - mean) ** 2, axis=0))
    return WeightedTruth(spectra, mean, spread, len(T))


# ---------------------------------------------------------------- model interface


def measured_site_jacobian(result_or_problem, x: np.ndarray | None = None) -> np.ndarray:
    """Unweighted Jacobian of a calibration problem's measured site positions, SI.

    The position rows of :meth:`Problem.jacobian` (eq. 2.11), which is SI:
    the rows of :func:`calib.kinematics.jacobian.site_jacobian` for the points
    of the problem with a measured position, stacked.

    Parameters
    ----------
    result_or_problem : Problem or CalibrationResult
        The calibration problem (its measured positions, point by point), or a
        result, whose problem is used.
    x : array, shape (n_estimated,), optional
        Values [SI] of the estimated parameters at which to linearize; default
        the problem's initial values, or the result's estimates (the thesis
        uses the Jacobian of the final static iteration).

    Returns
    -------
    array, shape (3 n_position_points, n_estimated)
        ``d position / d parameter`` [m/m, m/rad, m per reading unit for ``k``],
        rows ``x, y, z`` (world frame) of each point with a measured position,
        in the order of ``problem.data``; attitude rows are left out.
    """
    if isinstance(result_or_problem, Problem):
        problem = result_or_problem
        default = problem.initial()
    else:
        problem = getattr(result_or_problem, "problem", None)
        model = getattr(result_or_problem, "model", None)
        if not isinstance(problem, Problem) or model is None:
            raise CalibInputError(
                "measured_site_jacobian: expected a calib Problem or CalibrationResult, got "
                f"{type(result_or_problem).__name__}"
            )
        default = model.vector()[list(problem.estimate)]
    xv = default if x is None else np.asarray(x, dtype=float)
    if xv.shape != (len(problem.estimate),):
        raise CalibInputError(
            f"x: expected {len(problem.estimate)} estimated parameter values [SI], "
            f"got shape {xv.shape}"
        )
    pos = problem.rows.is_position
    if not pos.any():
        raise CalibInputError(
            "measured_site_jacobian: the problem has no position rows (use_position=False or "
            "no measured positions)"
        )
    return problem.jacobian(xv)[pos]


def receptance_from_inertance(H: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """Receptance ``H / (-w^2)`` [m/N] from inertance [(m/s^2)/N].

    Wrapper of :func:`calib.frf.estimate.inertance_to_receptance`, for feeding
    accelerometer FRFs to :func:`decompose`.

    Parameters
    ----------
    H : complex array, shape (..., n_freq)
        Inertance FRFs [(m/s^2)/N].
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz].

    Returns
    -------
    complex array, shape (..., n_freq)
        Receptance [m/N]; NaN at 0 Hz, which :func:`decompose` accepts only
        with zero weight (or drop that line).
    """
    return inertance_to_receptance(H, freq_hz)
