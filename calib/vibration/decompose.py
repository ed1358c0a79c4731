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
with :func:`calib.frf.forms.convert_frf`.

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

Several postures are stacked into one problem by
:mod:`calib.vibration.postures`, which also gives the estimate to expect when
the true parameter vibration differs from posture to posture.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from calib.errors import CalibInputError
from calib.static.identifiability import (
    IdentifiabilityReport,
    analyze,
    format_combination,
)
from calib.static.linalg import column_norms

from .decomposition import CombinationSpectrum, Decomposition
from .jacobian import measured_site_jacobian
from .loaded import line_jacobians
from .noise import noise_blocks, propagate, residual_expectation, solve_operator
from .noise import noise_dof as _block_dof
from .solver import (
    ScaledPinv,
    clean_spectra,
    line_batches,
    line_weights,
    mean_gram_root,
    parameter_names,
    per_line_svd,
    rank_rtol,
    real_matrix,
    spectra_matrix,
    unit_factor_array,
)

__all__ = [
    "CombinationSpectrum",
    "Decomposition",
    "decompose",
    "measured_site_jacobian",
]

# ---------------------------------------------------------------- decomposition


def decompose(
    jacobian: np.ndarray,
    spectra: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    rtol: float = 1e-8,
    names: Sequence[str] | None = None,
    unit_factors: np.ndarray | None = None,
    noise: np.ndarray | None = None,
    noise_dof: float | np.ndarray | None = None,
    tilt: np.ndarray | None = None,
    freq_hz: np.ndarray | None = None,
    structure: np.ndarray | None = None,
    static_jacobian: np.ndarray | None = None,
    static_tilt: np.ndarray | None = None,
    static_covariance: np.ndarray | None = None,
    static_spectra: np.ndarray | None = None,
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
    noise : array, optional
        Noise covariance of the spectra rows [(m/N)^2]: variances, shape
        (n_rows, n_freq), or Hermitian blocks of consecutive rows, shape
        (n_blocks, k, k, n_freq) (:func:`calib.vibration.noise.noise_blocks`;
        one 3x3 block per posture for the world x, y, z of an accelerometer).
        With it the standard errors are ``sqrt(diag(P Sigma P^T))`` for the
        estimate ``beta = P Y`` (docs/decomposition.md), not the residual scatter.
    noise_dof : float or array of shape (n_blocks,), optional
        Complex degrees of freedom of each block of an estimated ``noise``
        (``M (P - 1)`` of a robust-method FRF); None: known exactly.
    tilt : array, shape (n_rows, n_params), optional
        The gravity-tilt term of accelerometer rows
        (:func:`calib.vibration.loaded.gravity_tilt`) [m/s^2 per SI unit]:
        the Jacobian of line ``f`` is then ``jacobian + tilt / (2 pi f)^2``
        (:func:`calib.vibration.loaded.line_jacobians`), for the solve, the
        standard errors, the residual and the identifiability alike.
    freq_hz : array, shape (n_freq,), optional
        The lines [Hz] (> 0); required with ``tilt``.
    structure : array, shape (n_rows, n_params), optional
        The Jacobian that decides what is identifiable (default: the one
        solved with). Give the unloaded, rigid Jacobian of the same postures
        when ``jacobian`` is taken at the sagged posture or ``tilt`` is on:
        those corrections (0.2-2 % of a column) make directions the geometry
        cannot separate formally identifiable, with singular values of
        1e-4 to 1e-6 of the largest that only the load model determines
        (docs/decomposition.md). The solve still uses every direction of the
        corrected Jacobian above ``rtol`` (so no part of the data leaks into
        the identifiable estimates); parameters that are identifiable there
        but not in ``structure`` get no standard error, and the identifiable
        combinations are those of ``structure``'s redundant groups.
    static_jacobian : array, shape (n_rows, n_params, k), optional
        ``dX/dp_j``: the Jacobian's derivatives by the ``k`` uncertain
        parameters ``p`` of the static model it comes from
        (:func:`calib.vibration.static_errors.jacobian_sensitivity`)
        [m per SI unit of the column per SI unit of ``p_j``]; with
        ``static_covariance`` (and ``noise``) the standard errors count the
        static model's uncertainty: ``G Sigma_p G^H`` with ``G = -P [dX/dp_j
        beta]_j`` per line (errors in variables, :mod:`calib.vibration.static_errors`).
    static_tilt : array, shape (n_rows, n_params, k), optional
        ``d tilt / d p_j`` likewise, with ``tilt`` (the line's derivative is
        ``static_jacobian + static_tilt / (2 pi f)^2``).
    static_covariance : array, shape (k, k), optional
        ``Sigma_p`` of those parameters
        (:func:`calib.vibration.static_errors.static_posterior`) [SI^2].
    static_spectra : complex array, shape (n_rows, n_params, n_freq), optional
        The parameter spectra each row's Jacobian error multiplies in ``G``
        (default the estimate ``beta`` at every row: exact to first order when
        every row sees the same parameter vibration). With stacked postures
        whose true vibrations differ, the estimate's error about the
        matrix-weighted truth is ``-P [dX_p/dp_j delta_p]_j dp`` with each
        posture's own truth ``delta_p`` (docs/decomposition.md): a lab can
        give those rows here.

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

    Without ``noise``, standard errors come from the scatter of the residuals
    at each line, ``s_f^2 = sum_i w_if |r_if|^2 / (n_f - rank_f)`` with ``n_f``
    the rows of nonzero weight, and ``std = sqrt(diag((X^T W X)^+)) s_f``. That
    scatter holds whatever the model cannot fit; stacked postures whose true
    parameter vibrations differ put that difference in it, and the standard
    errors then overstate the error about the matrix-weighted truth
    (docs/decomposition.md). With ``noise`` (the measured spectra's own noise
    covariance) they are the sandwich ``sqrt(diag(P Sigma P^T))``, with the
    Welch-Satterthwaite degrees of freedom of an estimated ``Sigma`` in
    :attr:`Decomposition.std_dof`. With the ``static_*`` arguments :attr:`std`
    is the total, :attr:`Decomposition.std_noise` the noise's part and
    :attr:`Decomposition.std_static` the static model's.
    """
    X = real_matrix(jacobian, "jacobian")
    n, m = X.shape
    Y = spectra_matrix(spectra, "spectra", n)
    F = Y.shape[1]
    W = line_weights(weights, n, F)
    rtol = rank_rtol(rtol)
    names_t = parameter_names(names, m)
    f = unit_factor_array(unit_factors, m)
    W_full = np.ones((n, 1)) if W is None else (W[:, None] if W.ndim == 1 else W)
    Y = clean_spectra(Y, np.broadcast_to(W_full, Y.shape), "spectra")
    Xf = None  # one Jacobian per line with the gravity tilt
    if tilt is not None:
        if freq_hz is None:
            raise CalibInputError("tilt: needs freq_hz, the lines [Hz]")
        T = real_matrix(tilt, "tilt")
        if T.shape != X.shape:
            raise CalibInputError(
                f"tilt: expected shape {X.shape} like the jacobian, got {T.shape}"
            )
        fr = np.asarray(freq_hz, dtype=float)
        if fr.shape != (F,):
            raise CalibInputError(f"freq_hz: expected {F} lines like the spectra, got {fr.shape}")
        Xf = line_jacobians(X, T, fr)

    dX = _static_terms(static_jacobian, static_tilt, static_covariance, X.shape, tilt, noise)
    if dX is not None:
        Ks = np.asarray(static_covariance, dtype=float)
        P_all = np.empty((F, m, n))

    # identifiability before the solve
    w_rep = np.ones(n) if W is None else (W if W.ndim == 1 else W.mean(axis=1))
    Xr = X * np.sqrt(w_rep)[:, None] if Xf is None else mean_gram_root(Xf, W_full)
    if structure is None:
        report = analyze(Xr, names_t, unit_factors=f, rtol=rtol)
    else:
        S = real_matrix(structure, "structure")
        if S.shape != X.shape:
            raise CalibInputError(
                f"structure: expected shape {X.shape} like the jacobian, got {S.shape}"
            )
        report = analyze(S * np.sqrt(w_rep)[:, None], names_t, unit_factors=f, rtol=rtol)
    D = column_norms(Xr)
    A, groups = _combination_rows(report, f)
    Sig = None if noise is None else noise_blocks(noise, n, F)
    if Sig is not None:
        nu = _block_dof(noise_dof, Sig.shape[0])
        nvar, ndof = np.empty((m, F)), np.empty((m, F))
        cnvar, cndof, expect = np.empty((len(A), F)), np.empty((len(A), F)), np.empty(F)
        Wn = np.broadcast_to(W_full, (n, F))

        def _noise_lines(sl: slice, P: np.ndarray) -> None:
            """Sandwich variances of the lines ``sl`` from their solve operators."""
            if dX is not None:
                P_all[sl] = P
            nvar[:, sl], ndof[:, sl] = propagate(P, Sig[..., sl], nu)
            if len(A):
                cnvar[:, sl], cndof[:, sl] = propagate(
                    np.einsum("qm,fmn->fqn", A, P), Sig[..., sl], nu
                )
            expect[sl] = residual_expectation(
                X if Xf is None else Xf[sl], P, Sig[..., sl], Wn[:, sl]
            )

    if Xf is None and (W is None or W.ndim == 1):  # one SVD for all lines
        sw = np.sqrt(w_rep)
        U, s, Vt = np.linalg.svd(Xr / D, full_matrices=False)
        k = min(report.rank, len(s)) if structure is None else _rank(s, rtol)
        pinv = ScaledPinv(Vt[:k], 1.0 / s[:k], D)
        beta = (pinv.Vt.T @ (pinv.inv_s[:, None] * (U[:, :k].T @ (sw[:, None] * Y)))) / D[:, None]
        cdiag = np.broadcast_to(pinv.quad(np.eye(m))[:, None], (m, F))
        ident = np.broadcast_to((pinv.estimable(np.eye(m)) & report.identifiable)[:, None], (m, F))
        rank = np.full(F, k)
        n_eff = np.full(F, int(np.count_nonzero(w_rep > 0)))
        cvar = np.broadcast_to(pinv.quad(A)[:, None], (len(A), F))
        cest = np.broadcast_to(pinv.estimable(A)[:, None], (len(A), F))
        if Sig is not None:
            P0 = solve_operator(U[None, :, :k], pinv.inv_s[None], pinv.Vt[None], sw[:, None], D)
            _noise_lines(slice(0, F), np.broadcast_to(P0, (F, m, n)))
    else:
        sw_all = np.sqrt(np.broadcast_to(W_full, (n, F)))
        beta = np.empty((m, F), complex)
        cdiag = np.empty((m, F))
        ident = np.empty((m, F), bool)
        rank = np.empty(F, int)
        cvar = np.empty((len(A), F))
        cest = np.empty((len(A), F), bool)
        eye = np.eye(m)
        for sl in line_batches(F, n, m):
            U, inv_s, Vt = per_line_svd(X if Xf is None else Xf[sl], sw_all[:, sl], D, rtol)
            pinv = ScaledPinv(Vt, inv_s, D)
            proj = np.einsum("fnk,nf->fk", U, sw_all[:, sl] * Y[:, sl]) * inv_s
            beta[:, sl] = np.einsum("fkm,fk->mf", Vt, proj) / D[:, None]
            cdiag[:, sl] = pinv.quad(eye)
            ident[:, sl] = pinv.estimable(eye) & report.identifiable[:, None]
            rank[sl] = np.count_nonzero(inv_s > 0, axis=1)
            if len(A):
                cvar[:, sl] = pinv.quad(A)
                cest[:, sl] = pinv.estimable(A)
            if Sig is not None:
                _noise_lines(sl, solve_operator(U, inv_s, Vt, sw_all[:, sl], D))
        n_eff = np.count_nonzero(np.broadcast_to(W_full, (n, F)) > 0, axis=0)

    gain = None
    if dX is not None:  # errors in variables: d beta = G dp per line
        Jd, Td = dX
        w2 = (2 * np.pi * np.asarray(freq_hz, dtype=float)) ** 2 if Td is not None else np.ones(F)
        B = beta[None] if static_spectra is None else _row_spectra(static_spectra, n, m, F)
        Xb = np.einsum("nmj,nmf->fnj", Jd, np.broadcast_to(B, (n, m, F)))
        if Td is not None:
            Xb = (
                Xb
                + np.einsum("nmj,nmf->fnj", Td, np.broadcast_to(B, (n, m, F))) / w2[:, None, None]
            )
        gain = -np.einsum("fmn,fnj->fmj", P_all, Xb)  # (F, m, k)

    fit = X @ beta if Xf is None else np.einsum("fnm,mf->nf", Xf, beta)
    residual = np.asarray(spectra, dtype=complex) - fit
    r_clean = Y - fit
    ssq = np.sum(W_full * np.abs(r_clean) ** 2, axis=0)
    ysq = np.sum(W_full * np.abs(Y) ** 2, axis=0)
    dof = n_eff - rank
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.where(dof > 0, ssq / np.maximum(dof, 1), np.nan)
        explained = np.where(ysq > 0, 1.0 - ssq / ysq, np.nan)
    std_res = np.where(ident, np.sqrt(cdiag * s2[None, :]), np.nan)
    if Sig is None:
        std, std_dof, ratio = (
            std_res,
            np.broadcast_to(dof.astype(float), (m, F)),
            np.full(F, np.nan),
        )
    else:
        std = np.where(ident, np.sqrt(nvar), np.nan)
        std_dof = ndof
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(expect > 0, ssq / expect, np.nan)
    std_noise, std_static = std, None
    if gain is not None:
        svar = np.einsum("fmj,jk,fmk->mf", gain, Ks, gain.conj()).real
        std_static = np.where(ident, np.sqrt(svar), np.nan)
        std = np.sqrt(std_noise**2 + svar)
        # Welch-Satterthwaite with the static part known
        std_dof = std_dof * (std**2 / np.where(std_noise > 0, std_noise, np.nan) ** 2) ** 2

    combos = []
    for q, (members, coeffs, coeffs_si, label) in enumerate(groups):
        spec = A[q] @ beta
        cv = cvar[q] * s2 if Sig is None else cnvar[q]
        cdof = dof.astype(float) if Sig is None else cndof[q]
        cstd = np.where(cest[q], np.sqrt(cv), np.nan)
        extra: dict = {}
        if gain is not None:
            cg = np.einsum("m,fmj->fj", A[q], gain)
            cs = np.einsum("fj,jk,fk->f", cg, Ks, cg.conj()).real
            tot = np.sqrt(cstd**2 + cs)
            cdof = cdof * (tot**2 / np.where(cstd > 0, cstd, np.nan) ** 2) ** 2
            extra = dict(std_noise=cstd, std_static=np.where(cest[q], np.sqrt(cs), np.nan))
            extra["static_gain"] = cg
            cstd = tot
        combos.append(
            CombinationSpectrum(members, coeffs, coeffs_si, label, spec, cstd, cdof, **extra)
        )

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
        std_residual=std_res,
        std_dof=np.array(std_dof),
        noise_ratio=ratio,
        std_noise=std_noise,
        std_static=std_static,
        static_gain=gain,
    )


def _row_spectra(B: object, n: int, m: int, F: int) -> np.ndarray:
    """The checked ``static_spectra`` (n, m, F)."""
    a = np.asarray(B)
    if a.shape != (n, m, F) or not np.all(np.isfinite(a)):
        raise CalibInputError(
            f"static_spectra: expected finite values of shape ({n}, {m}, {F}), got {a.shape}"
        )
    return a.astype(complex)


def _static_terms(J, T, K, shape, tilt, noise):
    """The checked ``(dX/dp, d tilt/dp or None)`` of the errors in variables, or None."""
    if J is None and K is None and T is None:
        return None
    if J is None or K is None or noise is None:
        raise CalibInputError(
            "static_jacobian, static_covariance: give both, with noise (the standard "
            "errors they add to are the noise's)"
        )
    Jd = np.asarray(J, dtype=float)
    if Jd.ndim != 3 or Jd.shape[:2] != shape or not np.all(np.isfinite(Jd)):
        raise CalibInputError(
            f"static_jacobian: expected finite values of shape ({shape[0]}, {shape[1]}, k), "
            f"got {Jd.shape}"
        )
    k = Jd.shape[2]
    Kd = np.asarray(K, dtype=float)
    if Kd.shape != (k, k) or not np.all(np.isfinite(Kd)) or not np.allclose(Kd, Kd.T):
        raise CalibInputError(
            f"static_covariance: expected a finite symmetric ({k}, {k}) matrix, got {Kd.shape}"
        )
    if (T is None) != (tilt is None):
        raise CalibInputError("static_tilt: give it exactly when tilt is given")
    Td = None
    if T is not None:
        Td = np.asarray(T, dtype=float)
        if Td.shape != Jd.shape or not np.all(np.isfinite(Td)):
            raise CalibInputError(
                f"static_tilt: expected finite values of shape {Jd.shape}, got {Td.shape}"
            )
    return Jd, Td


def _rank(s: np.ndarray, rtol: float) -> int:
    """Numerical rank of singular values ``s`` (descending) at ``rtol``."""
    return int(np.count_nonzero(s > rtol * s[0])) if len(s) and s[0] > 0 else 0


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
