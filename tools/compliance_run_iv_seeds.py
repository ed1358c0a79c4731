"""Run IV over several noise seeds: the rigid fit against the fit with the windup terms.

docs/compliance.md quotes what this prints. The lab is the default campaign's
(``calbench static``: every compliant joint, servo jitter and backlash,
warm-up, gravity) or, with ``--windup-only``, the A4 with only its drives'
windup and the CMA (no servo jitter). Per seed: held-out error against the
exact positions over the noise floor for both fits, the noise check's p of
the rigid fit, the nested chi-square difference and its p, and each term's
``z`` against the lab's truth ``1 / k``.

    python tools/compliance_run_iv_seeds.py [--seeds N] [--windup-only]
"""

from __future__ import annotations

import argparse

import numpy as np

from bench.robot.a4 import a4_nominal
from bench.robot.compliance import A4_STATIC_COMPLIANCE
from bench.static.campaign import StaticCampaignConfig, declared_noise, make_lab
from bench.static.compliance_fit import identify_compliance
from bench.static.experiments import collect_run, robot_repeatability, thesis_runs
from bench.static.lab import StaticLab
from bench.static.synthetic import perturb
from calib.static.identify import identify
from calib.static.noise import NoiseModel
from calib.static.results import position_errors

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Print one line per seed and the medians."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--windup-only", action="store_true")
    args = ap.parse_args(argv)
    config = StaticCampaignConfig()
    if args.windup_only:
        nominal = a4_nominal()
        windup = tuple(c for c in A4_STATIC_COMPLIANCE if c.kind == "hinge" and c.axis == "z")
        truth = perturb(nominal, np.random.default_rng(config.seed))
        lab = StaticLab(truth, nominal, servo=None, warmup=None, compliance=windup)
        noise, sigma = NoiseModel(position=lab.cma.noise), lab.cma.noise
    else:
        lab = make_lab(config, np.random.default_rng(config.seed))
        noise = declared_noise(lab)
        sigma = robot_repeatability(lab, np.random.default_rng(1), approach="one-way").pooled_std
    spec = {s.name: s for s in thesis_runs()}["IV"]
    rows = []
    for seed in range(args.seeds):
        run = collect_run(lab, spec, np.random.default_rng(100 + seed))
        rigid = identify(lab.controller, run.data, noise=noise)
        fit = identify_compliance(lab, run, rigid, noise, sigma)
        assert fit is not None
        floor = fit.validation.noise_floor
        e = position_errors(rigid.model, run.holdout_exact)
        r_rigid = float(np.sqrt(np.mean(e**2))) / floor
        r_fit = fit.validation.holdout_rms_after / floor
        z = {k: round(t["z"], 2) for k, t in fit.terms().items()}
        rows.append((r_rigid, r_fit, fit.nested.p_value))
        print(
            f"seed {100 + seed}: held-out / floor rigid {r_rigid:.2f}, with terms {r_fit:.2f}; "
            f"rigid noise check p {rigid.noise_check.p_value:.2g}; nested delta chi2 "
            f"{fit.nested.delta_chi2:.1f} / {fit.nested.dof}, p {fit.nested.p_value:.2g}; z {z}",
            flush=True,
        )
    med = np.median(np.array(rows), axis=0)
    print(f"median: rigid {med[0]:.2f}, with terms {med[1]:.2f}, nested p {med[2]:.2g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
