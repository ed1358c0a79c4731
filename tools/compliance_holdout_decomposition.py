"""Where the held-out error of the compliance fits comes from, against the lab's truth.

docs/compliance.md, "Held-out error: model error and noise", quotes what this
prints. It replays the draws of ``calbench static`` (default seed: the lab, the
preliminary runs, the plan, the held-out postures, runs I-IV in order), so its
first table is the campaign's own, and then takes the held-out error apart:

- **model error**: the same compliance fit to the exact data (no servo jitter,
  no CMA noise) against the exact held-out positions, with the lab's effects
  switched off one at a time (the load, the warm-up, the servos' backlash,
  gravity) and with 0-3 refits (``tau`` at the fitted chain);
- **noise by source**: run IV with only the CMA's noise or only the servos'
  jitter (the same random draws, the other source scaled to zero);
- **over noise draws**: the same lab, plan and held-out postures, run IV measured
  with ``--draws`` further seeds: the held-out error over the floor and over
  its covariance prediction, the p of the held-out check, the Mahalanobis
  distance of the estimates from the expected ones (chi-square with the rank
  when the covariance is right) and the rms z of the terms against the truth;
- **what the lab does not do**: run IV once more with the side of each chain
  joint's lost motion chosen by the sign of the load's torque on it instead of
  the approach (the lab's servos keep the approach side: friction holds the
  link there), to show what the compliance terms could not represent.

    python tools/compliance_holdout_decomposition.py [--draws N]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, fields, replace

import numpy as np

from bench.robot.a4 import a4_random_postures
from bench.robot.masses import a4_mass_table, with_compliance
from bench.static.campaign import StaticCampaignConfig, _plan, declared_noise, make_lab
from bench.static.compliance_fit import (
    ComplianceFit,
    declare_load,
    identify_compliance,
    lab_parameters,
)
from bench.static.experiments import (
    CalibrationRun,
    cma_repeatability,
    collect_run,
    robot_repeatability,
    thesis_runs,
    warmup_drift,
)
from bench.static.lab import Load, Servo, StaticLab
from calib.kinematics.compliance import generalized_forces
from calib.kinematics.model import ComplianceTerm
from calib.static.base import select_base
from calib.static.identify import identify
from calib.static.results import position_errors
from calib.units import INCH

__all__ = ["main", "replay"]


def replay(config: StaticCampaignConfig, change=None):
    """The campaign's lab, declared sigma, plan, held-out postures and runs, same draws.

    ``change`` (lab -> lab) alters the lab after the preliminary runs; a change of
    a noise's size keeps every draw (the instruments draw whatever their size).
    """
    rng = np.random.default_rng(config.seed)
    lab = make_lab(config, rng)
    cma_repeatability(lab, rng)
    one = robot_repeatability(lab, rng, approach="one-way")
    robot_repeatability(lab, rng, approach="random")
    if lab.warmup is not None:
        warmup_drift(lab, rng)
    plan = _plan(config, lab, rng)
    held = a4_random_postures(rng, config.n_holdout)
    lab = lab if change is None else change(lab)
    runs = {s.name: collect_run(lab, s, rng, plan=plan, holdout=held) for s in thesis_runs()}
    return lab, one.pooled_std, plan, held, runs


def _fit(lab: StaticLab, run: CalibrationRun, sigma: float, noise=None) -> ComplianceFit:
    """The campaign's compliance fit; ``noise`` the declared one (default: the lab's)."""
    noise = declared_noise(lab) if noise is None else noise
    rigid = identify(lab.controller, run.data, noise=noise)
    fit = identify_compliance(lab, run, rigid, noise, sigma)
    assert fit is not None
    return fit


def _model_error(lab, noise, plan, held, load: Load | None, refits: int) -> list[float]:
    """Held-out error [in] of the compliance fit of exact data after 0..refits refits."""
    spec = {s.name: s for s in thesis_runs()}["IV"]
    lab_r = replace(lab, cma=replace(lab.cma, zero_shift=np.asarray(spec.cma_shift, float)))
    rng = np.random.default_rng(0)  # no draw is used: exact data
    kw = dict(t_meas=spec.t_meas, t_zero=spec.t_zero, load=load, noise=False)
    d, h = (declare_load(lab_r.measure(theta, rng, **kw), lab, load) for theta in (plan, held))
    model = with_compliance(lab.controller, lab_parameters(lab), a4_mass_table())
    res = identify(model, d, params=select_base(model, d, noise=noise), noise=noise)
    out = [float(np.sqrt(np.mean(position_errors(res.model, h) ** 2))) / INCH]
    for _ in range(refits):
        res = identify(res.model, d, params=res.estimated, noise=noise)
        out.append(float(np.sqrt(np.mean(position_errors(res.model, h) ** 2))) / INCH)
    return out


@dataclass(frozen=True)
class _SideServo(Servo):
    """Servo whose lost motion sits on a given side per posture and joint (not the approach)."""

    side: np.ndarray | None = None

    def offsets(self, rng, n_postures, *, jitter=True):
        jit = self.jitter * rng.standard_normal((n_postures, len(self.jitter)))
        return (jit if jitter else 0 * jit) + 0.5 * self.backlash * self.side


@dataclass(frozen=True, eq=False)
class _LoadSideLab(StaticLab):
    """The lab with the load's torque, where there is one, choosing the lost motion's side."""

    def site_positions(self, rigid, V, rng, *, load=None, approach=None, sites=None, noise=True):
        if load is None or self.servo is None:
            return super().site_positions(
                rigid, V, rng, load=load, approach=approach, sites=sites, noise=noise
            )
        V = np.atleast_2d(V)
        n, Q = rigid.n_joints, len(V)
        joints = tuple(ComplianceTerm(f"theta0{i + 1}") for i in range(n))
        m = replace(rigid, masses=a4_mass_table(), compliance=joints)
        tau = generalized_forces(m, V, np.zeros((Q, 3)), np.tile(load.force, (Q, 1)), 0 * V[:, :3])
        s = self.servo
        servo = _SideServo(s.jitter, s.backlash, s.approach, side=np.where(tau >= 0, 1.0, -1.0))
        return StaticLab.site_positions(
            replace(self, servo=servo), rigid, V, rng, load=load, sites=sites, noise=noise
        )


def _mahalanobis(fit: ComplianceFit) -> tuple[float, int]:
    res, exp = fit.result, fit.expected
    ok = res.identifiability.identifiable
    idx = np.array(res.estimated)[ok]
    D = np.sqrt(np.diag(res.covariance)[ok])
    d = (res.model.vector()[idx] - exp.model.vector()[idx]) / D
    w, V = np.linalg.eigh(res.covariance[np.ix_(ok, ok)] / np.outer(D, D))
    keep = w > w.max() * 1e-10  # the identifiable subspace, columns scaled
    return float(np.sum((V[:, keep].T @ d) ** 2 / w[keep])), int(keep.sum())


def _line(name: str, fit: ComplianceFit) -> str:
    v, h = fit.validation, fit.holdout
    z = np.array([t["z"] for t in fit.terms().values()])
    m2, rank = _mahalanobis(fit)
    return (
        f"{name}: held-out {v.holdout_rms_after / INCH:.5f} in = "
        f"{v.holdout_rms_after / v.noise_floor:.2f}x floor, predicted "
        f"{h.predicted / v.noise_floor:.2f}x, held-out / predicted {h.rms / h.predicted:.2f} "
        f"(p {h.p_value:.2g}, k {h.dof:.1f}), model error {fit.model_error / v.noise_floor:.2f}x"
        f" floor, Mahalanobis {m2:.1f} / {rank}, z rms {np.sqrt(np.mean(z**2)):.2f} "
        f"max {np.abs(z).max():.2f} ({len(z)} terms)"
    )


def main(argv: list[str] | None = None) -> int:
    """Print the three parts (module doc)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=20)
    args = ap.parse_args(argv)
    config = StaticCampaignConfig()
    lab, sigma, plan, held, runs = replay(config)
    print("The default campaign (calbench static), compliance fits:", flush=True)
    fits = {name: _fit(lab, run, sigma) for name, run in runs.items()}
    for name, fit in fits.items():
        print("  " + _line(name, fit), flush=True)
    floor = fits["IV"].validation.noise_floor / INCH
    noise = declared_noise(lab)
    load = {s.name: s for s in thesis_runs()}["IV"].load

    print(f"\nModel error of run IV [in] (floor {floor:.5f} in), refits 0, 1, ...:", flush=True)
    for label, lab_v, ld, refits in (
        ("the campaign's lab", lab, load, 3),
        ("without the load (run II's physics)", lab, None, 1),
        ("without the warm-up", replace(lab, warmup=None), load, 1),
        ("without the servos (no backlash)", replace(lab, servo=None), load, 1),
        ("without gravity (the load alone)", replace(lab, gravity=False), load, 1),
    ):
        e = _model_error(lab_v, noise, plan, held, ld, refits)
        print(f"  {label}: " + ", ".join(f"{x:.6f} ({x / floor:.2f}x)" for x in e), flush=True)

    print("\nRun IV's noise by source (same draws):", flush=True)

    def cma_only(lb: StaticLab) -> StaticLab:
        return replace(lb, servo=replace(lb.servo, jitter=0 * lb.servo.jitter))

    def jitter_only(lb: StaticLab) -> StaticLab:
        return replace(lb, cma=replace(lb.cma, noise=0.0))

    for label, change in (("CMA noise only", cma_only), ("servo jitter only", jitter_only)):
        lab_v, _, _, _, runs_v = replay(config, change)
        f = _fit(lab_v, runs_v["IV"], sigma, noise)  # the weighting of the campaign
        v = f.validation
        print(
            f"  {label}: held-out {v.holdout_rms_after / INCH:.5f} in = "
            f"{v.holdout_rms_after / v.noise_floor:.2f}x floor",
            flush=True,
        )

    print(f"\nRun IV over {args.draws} further noise draws (same lab, plan, held-out):", flush=True)
    spec = {s.name: s for s in thesis_runs()}["IV"]
    rows = []
    for s in range(args.draws):
        run = collect_run(lab, spec, np.random.default_rng(3000 + s), plan=plan, holdout=held)
        fit = _fit(lab, run, sigma)
        v, h = fit.validation, fit.holdout
        z = np.array([t["z"] for t in fit.terms().values()])
        m2, rank = _mahalanobis(fit)
        rows.append(
            (
                v.holdout_rms_after / v.noise_floor,
                h.predicted / v.noise_floor,
                (h.rms / h.predicted) ** 2,
                h.p_value,
                m2 / rank,
                float(np.mean(z**2)),
            )
        )
        print(f"  draw {s}: " + _line("IV", fit).split(": ", 1)[1], flush=True)
    a = np.array(rows).reshape(-1, 6)
    if len(a):
        print(
            f"  median held-out {np.median(a[:, 0]):.2f}x floor, "
            f"predicted {np.median(a[:, 1]):.2f}x; "
            f"mean (held-out / predicted)^2 {a[:, 2].mean():.2f}; "
            f"p < 0.05 in {np.sum(a[:, 3] < 0.05)} of {len(a)}, smallest p {a[:, 3].min():.2g}; "
            f"mean Mahalanobis / rank "
            f"{a[:, 4].mean():.3f}; z rms over all draws {np.sqrt(a[:, 5].mean()):.2f}",
            flush=True,
        )

    print("\nNot the lab's physics: the load's torque takes up the lost motion (draw 0):")
    side = _LoadSideLab(**{f.name: getattr(lab, f.name) for f in fields(StaticLab)})
    for label, lab_v in (("the committed lab", lab), ("the load chooses the side", side)):
        run = collect_run(lab_v, spec, np.random.default_rng(3000), plan=plan, holdout=held)
        print(f"  {label}: " + _line("IV", _fit(lab_v, run, sigma)).split(": ", 1)[1], flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
