"""The static term G of the complete decomposition: every variant measured, from a run folder.

Run:  python tools/eiv_variants.py RUN_FOLDER [RUN_FOLDER ...] [--markdown]

``RUN_FOLDER`` is a finished ``calbench run --out RUN_FOLDER --seed S`` (its seed is read
from ``summary.json``). The run is resumed on a temporary copy (``run_all(resume=True)``,
about a CPU-minute: the static and vibration sessions are read back, the decompositions
redone) with :func:`bench.report.complete.complete_json` wrapped to keep the complete
decomposition's inputs, then each estimator and each static term ``G`` is measured
(docs/decomposition.md, "What else was tried in G"): rms |z| over the lines of every
identifiable parameter and combination (nine or eight parameters and six or seven
combinations, 15 in all), printed as the range over those.

Estimators (``beta = P Y`` per line, their own matrix-weighted truth ``P [X_p delta_p]``
as the target):

- ``full``: the decomposition of ``calbench run`` (every direction of the sagged
  Jacobian above rtol 1e-8);
- ``rigid rank``: the sagged Jacobian truncated to the rigid Jacobian's rank;
- ``null(S) = 0``: the components in the rigid Jacobian's null space (column-scaled)
  held at zero, i.e. a prior of zero variance on the sag-lifted directions;
- ``ridge EB``: a ridge prior ``s ~ N(0, tau^2 I)`` on the column-scaled parameters,
  ``tau`` and the residual scale by marginal likelihood per line (empirical Bayes).

Static terms (``G = -P [dX_p/dp_j b_p]_j`` with ``b_p`` below; ``Sigma_p`` the run's
static posterior):

- ``estimate`` (user): ``b_p = beta``, what ``calbench run`` reports;
- ``per-posture truth`` (lab): ``b_p = delta_p``;
- ``weighted truth`` (lab), ``plain mean truth`` (lab), ``estimate at rtol 1e-3`` (user);
- ``per-posture min-norm`` (user): ``beta + X_p^+ r_p`` (column-scaled);
- ``per-posture Bayes`` (user): ``beta + E[u_p | r_p]`` with ``u_p ~ N(0, tau_u^2 I)``
  (column-scaled, ``tau_u`` from the residual's size), plus the posterior covariance of
  ``u_p`` carried through ``G``.

And, lab-only, each estimator's bias for a constant truth (the leak of its prior into the
identifiable items: every posture given the mean of the postures' truths) and the first-order
check: ``(beta - target - G dp) / std_noise`` with the
per-posture truths and the actual static error ``dp = p_hat - p_true`` (``models.json``):
about 1 when the first order explains the error.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np


def capture(run: Path) -> dict:
    """Resume ``run`` on a temporary copy; the complete decomposition's inputs."""
    import bench.pipeline as pl

    seed = int(json.loads((run / "summary.json").read_text())["seed"])
    got: dict = {"seed": seed}
    orig = pl.complete_json

    def keep(session, records, cov=None, per_posture=None):
        # the run's decomposition with run I's fit, not the lab's check that follows it
        # (decomposition/complete_true_static, decomposed without a static posterior)
        if "session" not in got:
            got.update(session=session, records=records, cov=cov)
        return orig(session, records, cov, per_posture)

    with tempfile.TemporaryDirectory() as tmp:
        dst = Path(tmp) / "run"
        shutil.copytree(run, dst)
        pl.complete_json = keep
        try:
            pl.run_all(dst, seed=seed, resume=True)
        finally:
            pl.complete_json = orig
    if got.get("cov") is None:
        raise SystemExit(f"{run}: the run has no static posterior (no compliance fit)")
    return got


def static_error(run: Path, seed: int) -> tuple[np.ndarray, list[str]]:
    """``p_hat - p_true`` over the posterior's parameters (the lab's truth: lab-only)."""
    from bench.dynamics import A4_VIBRATION_COMPLIANCE
    from bench.pipeline import _sag_model
    from bench.robot.masses import with_true_compliance
    from bench.static.saved_campaign import load_static_campaign
    from bench.vibration.static_prior import campaign_posterior

    si = json.loads((run / "vibration" / "models.json").read_text())
    saved = load_static_campaign(run / "static", truth_si=si["truth"], final_si=si["run_I"])
    sag = _sag_model(saved.final_model, si["run_I_compliance"])
    post = campaign_posterior(run / "static", sag, saved.truth, seed)
    tm = with_true_compliance(saved.truth, A4_VIBRATION_COMPLIANCE)
    hat = sag.vector()
    tru = tm.vector()
    return np.array(
        [hat[sag.parameter(n).index] - tru[tm.parameter(n).index] for n in post.names]
    ), list(post.names)


class Problem:
    """The stacked lines of the complete decomposition, from its records."""

    def __init__(self, got: dict) -> None:
        from bench.report.complete import exact_records
        from calib.static.linalg import column_norms
        from calib.vibration.decompose import _combination_rows
        from calib.vibration.solver import mean_gram_root

        s, recs = got["session"], got["records"]
        dec = s.decomposition
        self.cov, self.recs, self.dec = got["cov"], recs, dec
        cols = [recs[0].names.index(n) for n in dec.names]
        self.w2 = (2 * np.pi * s.freq_hz) ** 2
        cat = np.concatenate
        X0, T = cat([r.jacobian[:, cols] for r in recs]), cat([r.tilt[:, cols] for r in recs])
        self.Xf = X0[None] + T[None] / self.w2[:, None, None]
        self.W = cat([r.weights for r in recs])
        self.Y = cat([r.receptance for r in recs])
        self.Yex = cat([r.receptance for r in exact_records(recs)])
        blocks = [r.world_noise() for r in recs]
        self.Sig = np.stack([b[0] for b in blocks])
        self.nu = np.array([b[1] for b in blocks], float)
        self.dJ = cat([r.static_jacobian[:, cols] for r in recs])
        self.dT = cat([r.static_tilt[:, cols] for r in recs])
        self.truths = np.stack([r.truth[cols] for r in recs])
        self.S = cat([r.structure[:, cols] for r in recs])
        self.F, self.n, self.m = self.Xf.shape
        self.npost = len(recs)
        A, _ = _combination_rows(dec.identifiability, dec.unit_factors)
        self.A = np.array([np.eye(self.m)[i] for i in np.flatnonzero(dec.identifiable)] + list(A))
        self.Xd = cat(
            [
                np.einsum("fnm,mf->nf", self.Xf[:, 3 * p : 3 * p + 3], self.truths[p])
                for p in range(self.npost)
            ]
        )
        self.D = column_norms(mean_gram_root(self.Xf, self.W))
        sw = np.sqrt(self.W)
        self.Xs = sw.T[:, :, None] * (self.Xf / self.D)

    # -- solve operators P (F, m, n): beta = P Y
    def _from_scaled(self, Ps: np.ndarray) -> np.ndarray:
        return Ps * np.sqrt(self.W).T[:, None, :] / self.D[None, :, None]

    def pinv(self, rtol: float = 1e-8, rank: int | None = None) -> np.ndarray:
        U, s, Vt = np.linalg.svd(self.Xs, full_matrices=False)
        keep = s > rtol * s[:, :1] if rank is None else np.arange(s.shape[1])[None] < rank
        inv = np.where(keep, 1 / np.where(keep, s, 1), 0)
        return self._from_scaled(np.einsum("fkm,fk,fnk->fmn", Vt, inv, U))

    def ridge(self, lam: np.ndarray, L: np.ndarray) -> np.ndarray:
        N = np.einsum("fnm,fnk->fmk", self.Xs, self.Xs) + lam[:, None, None] * L[None]
        return self._from_scaled(np.linalg.solve(N, np.transpose(self.Xs, (0, 2, 1))))

    def null_projector(self) -> np.ndarray:
        from scipy.linalg import null_space

        Ssc = np.sqrt(self.W.mean(axis=1))[:, None] * self.S / self.D
        N = null_space(Ssc, rcond=1e-8)
        return N @ N.T

    def eb_lambda(self) -> np.ndarray:
        """Per line, ML of ``y ~ CN(0, tau^2 Xs Xs^T + sig^2 I)``: ``sig^2 / tau^2`` (a grid)."""
        grid = np.logspace(-14, 2, 161)
        U, s, _ = np.linalg.svd(self.Xs, full_matrices=True)
        z2 = np.abs(np.einsum("fni,nf->fi", U, np.sqrt(self.W) * self.Y)) ** 2
        s2 = np.zeros_like(z2)
        s2[:, : s.shape[1]] = s**2
        best, lam = np.full(self.F, -np.inf), np.zeros(self.F)
        for L in grid:
            a = s2 / L + 1.0
            ll = -np.sum(np.log(a), axis=1) - self.n * np.log(np.mean(z2 / a, axis=1))
            up = ll > best
            best[up], lam[up] = ll[up], L
        return lam

    # -- what is measured
    def apply(self, P: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return self.A @ np.einsum("fmn,nf->mf", P, Y)

    def noise_var(self, P: np.ndarray) -> np.ndarray:
        from calib.vibration.noise import propagate

        return propagate(np.einsum("qm,fmn->fqn", self.A, P), self.Sig, self.nu)[0]

    def gain(self, P: np.ndarray, B: np.ndarray) -> np.ndarray:
        """``G`` (F, q, k); ``B`` (m, F) for every row or (npost, m, F) per posture."""
        B = np.broadcast_to(B, (self.n, self.m, self.F)) if B.ndim == 2 else np.repeat(B, 3, 0)
        Xb = np.einsum("nmj,nmf->fnj", self.dJ, B)
        Xb = Xb + np.einsum("nmj,nmf->fnj", self.dT, B) / self.w2[:, None, None]
        return -np.einsum("fqn,fnj->fqj", np.einsum("qm,fmn->fqn", self.A, P), Xb)

    def static_var(self, G: np.ndarray) -> np.ndarray:
        return np.einsum("fqj,jk,fqk->qf", G, self.cov, G.conj()).real

    def dXf(self) -> np.ndarray:
        return self.dJ[None] + self.dT[None] / self.w2[:, None, None, None]

    def posture_amplitudes(self, beta: np.ndarray) -> np.ndarray:
        """Per posture and line the complex ``a_p`` of ``Y_p ~ a_p X_p beta`` (least squares)."""
        a = np.empty((self.npost, self.F), complex)
        for p in range(self.npost):
            rows = slice(3 * p, 3 * p + 3)
            fit = np.einsum("fnm,mf->nf", self.Xf[:, rows], beta)
            w = self.W[rows]
            a[p] = np.sum(w * fit.conj() * self.Y[rows], 0) / np.sum(w * np.abs(fit) ** 2, 0)
        return a

    def per_posture_bayes(self, P: np.ndarray, beta: np.ndarray):
        """``beta + E[u_p | r_p]`` and the extra variance of ``u_p``'s posterior through ``G``."""
        sw = np.sqrt(self.W)
        r = sw * (self.Y - np.einsum("fnm,mf->nf", self.Xf, beta))
        H = np.einsum("fnm,fmk->fnk", self.Xs, P * self.D[None, :, None] / sw.T[:, None, :])
        IH = np.eye(self.n)[None] - H
        g = np.zeros(self.F)
        Sn = np.zeros((self.F, self.n, self.n), complex)
        for p in range(self.npost):
            rows = slice(3 * p, 3 * p + 3)
            g += np.sum(np.einsum("fnk,fkm->fnm", IH[:, :, rows], self.Xs[:, rows]) ** 2, (1, 2))
            Sn[:, rows, rows] = np.transpose(self.Sig[p], (2, 0, 1))
        Sn = Sn * (sw.T[:, :, None] * sw.T[:, None, :])
        en = np.einsum("fnk,fkl,fnl->f", IH, Sn, IH).real
        tau = np.maximum(np.sum(np.abs(r) ** 2, axis=0) - en, 0) / g
        PA = np.einsum("qm,fmn->fqn", self.A, P)
        dX = self.dXf()
        mean = np.empty((self.npost, self.m, self.F), complex)
        extra = np.zeros((len(self.A), self.F))
        for p in range(self.npost):
            rows = slice(3 * p, 3 * p + 3)
            Xp = self.Xs[:, rows]
            K = tau[:, None, None] * np.transpose(Xp, (0, 2, 1))
            Si = np.linalg.inv(np.einsum("fam,fmb->fab", Xp, K) + Sn[:, rows, rows])
            mean[p] = beta + np.einsum("fma,fab,bf->mf", K, Si, r[rows]) / self.D[:, None]
            C = tau[:, None, None] * np.eye(self.m) - np.einsum("fma,fab,fnb->fmn", K, Si, K).real
            C = C / np.outer(self.D, self.D)
            Kq = np.einsum("fqa,famj->fqmj", PA[:, :, rows], dX[:, rows])
            KS = np.einsum("fqmj,jk->fqmk", Kq, self.cov)
            extra += np.einsum("fqmk,fmn,fqnk->qf", KS, C, Kq, optimize=True)
        return mean, extra


def rms(err: np.ndarray, var: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.abs(err) ** 2 / var, axis=1))


def measure(got: dict, dp: np.ndarray) -> list[tuple[str, str, str, np.ndarray]]:
    """(estimator, comparison, who can compute it, rms |z| per item) rows."""
    pr = Problem(got)
    rigid = int(got["session"].decomposition.identifiability.rank)
    ests = {
        "full (calbench run)": pr.pinv(),
        f"rigid rank ({rigid})": pr.pinv(rank=rigid),
        "null(S) = 0": pr.ridge(np.full(pr.F, 1e6), pr.null_projector()),
        "ridge EB": pr.ridge(pr.eb_lambda(), np.eye(pr.m)),
    }
    rows = []
    for key, P in ests.items():
        beta = np.einsum("fmn,nf->mf", P, pr.Y)
        E, T, Ex = pr.apply(P, pr.Y), pr.apply(P, pr.Xd), pr.apply(P, pr.Yex)
        nv = pr.noise_var(P)
        Go = pr.gain(P, pr.truths)
        mean_t = pr.truths.mean(axis=0)  # every posture with the same truth: the leak of the prior
        bias = pr.apply(P, np.einsum("fnm,mf->nf", pr.Xf, mean_t)) - pr.A @ mean_t
        rows += [
            (key, "vs expectation, noise std", "", rms(E - Ex, nv)),
            (key, "vs own truth, noise std", "", rms(E - T, nv)),
            (
                key,
                "bias for a constant truth (mean of the postures'), noise std",
                "lab",
                rms(bias, nv),
            ),
            (
                key,
                "first order with actual dp, noise std",
                "lab",
                rms(E - T - np.einsum("fqj,j->qf", Go, dp), nv),
            ),
            (key, "G: per-posture truth", "lab", rms(E - T, nv + pr.static_var(Go))),
            (key, "G: estimate", "user", rms(E - T, nv + pr.static_var(pr.gain(P, beta)))),
        ]
        mean, extra = pr.per_posture_bayes(P, beta)
        vb = nv + pr.static_var(pr.gain(P, mean))
        rows.append((key, "G: per-posture Bayes + its covariance", "user", rms(E - T, vb + extra)))
        scaled = pr.posture_amplitudes(beta)[:, None, :] * beta[None]
        rows.append(
            (
                key,
                "G: estimate x per-posture amplitude",
                "user",
                rms(E - T, nv + pr.static_var(pr.gain(P, scaled))),
            )
        )
        if not key.startswith("null"):
            b0 = np.einsum("fmn,nf->mf", ests["null(S) = 0"], pr.Y)
            rows.append(
                (
                    key,
                    "G: the null(S) = 0 estimate",
                    "user",
                    rms(E - T, nv + pr.static_var(pr.gain(P, b0))),
                )
            )
        if key.startswith("full"):
            T_full = np.einsum("fmn,nf->mf", P, pr.Xd)
            beta3 = np.einsum("fmn,nf->mf", pr.pinv(1e-3), pr.Y)
            mn = np.stack(
                [
                    beta
                    + np.einsum(
                        "fmk,kf->mf",
                        np.linalg.pinv(pr.Xs[:, 3 * p : 3 * p + 3]),
                        np.sqrt(pr.W[3 * p : 3 * p + 3])
                        * (
                            pr.Y[3 * p : 3 * p + 3]
                            - np.einsum("fnm,mf->nf", pr.Xf[:, 3 * p : 3 * p + 3], beta)
                        ),
                    )
                    / pr.D[:, None]
                    for p in range(pr.npost)
                ]
            )
            for label, who, B in (
                ("G: weighted truth", "lab", T_full),
                ("G: plain mean truth", "lab", pr.truths.mean(axis=0)),
                ("G: estimate at rtol 1e-3", "user", beta3),
                ("G: per-posture min-norm", "user", mn),
            ):
                rows.append((key, label, who, rms(E - T, nv + pr.static_var(pr.gain(P, B)))))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="finished calbench run folders")
    ap.add_argument("--markdown", action="store_true", help="one Markdown table for all runs")
    args = ap.parse_args(argv)
    tables = []
    for run in args.runs:
        if not (run / "summary.json").is_file():
            print(f"{run}: not a calbench run folder (no summary.json)", file=sys.stderr)
            return 2
        print(f"{run}: resuming on a temporary copy", file=sys.stderr)
        got = capture(run)
        dp, _ = static_error(run, got["seed"])
        tables.append((got["seed"], measure(got, dp)))
    if args.markdown:
        head = " | ".join(f"seed {s}" for s, _ in tables)
        print(f"| estimator | comparison | who | {head} |")
        print("| --- | --- | --- |" + " --- |" * len(tables))
        for i, (est, what, who, _) in enumerate(tables[0][1]):
            cells = " | ".join(f"{t[i][3].min():.2f}-{t[i][3].max():.2f}" for _, t in tables)
            print(f"| {est} | {what} | {who} | {cells} |")
    else:
        for seed, rows in tables:
            print(f"seed {seed}")
            for est, what, who, z in rows:
                print(f"  {est:22s} {what:42s} {who:5s} {z.min():.2f}-{z.max():.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
