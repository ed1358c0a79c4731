"""Size of calib's first-order compliance model against the lab's exact equilibrium.

docs/compliance.md quotes what this prints: for a perturbed A4 with the lab's
compliant joints, run IV's 5 lb horizontal force and gravity, the largest
site deflection, the error of calib's model with ``tau`` from the true
geometry (second order: the change of ``tau`` with the deflection), and with
``tau`` from the nominal geometry (what a fit uses). Constants are imported
from the lab, never copied.

    python tools/compliance_first_order.py [--seed N] [--postures N]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from bench.robot.a4 import a4_nominal, a4_random_postures
from bench.robot.masses import a4_mass_table, compliance_truth
from bench.static.experiments import DEFAULT_LOAD
from bench.static.lab import StaticLab
from bench.static.synthetic import perturb
from calib.kinematics.chain import chain_frames
from calib.kinematics.compliance import compliant_chain
from calib.kinematics.model import ComplianceTerm
from calib.units import INCH

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Print the three figures (inches) for every compliant joint of the lab together."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--postures", type=int, default=30)
    args = ap.parse_args(argv)
    nominal = a4_nominal()
    rng = np.random.default_rng(args.seed)
    truth = perturb(nominal, rng)
    lab = StaticLab(truth, nominal, servo=None, warmup=None)
    V = lab.command(a4_random_postures(rng, args.postures))
    load = DEFAULT_LOAD
    exact = lab.site_positions(truth, V, rng, load=load, noise=False)
    terms = tuple(ComplianceTerm(n[2:], c) for n, c in compliance_truth(lab.compliance).items())
    N = len(V)
    g = np.tile(lab.mujoco_model(truth).opt.gravity, (N, 1))
    F, P = np.tile(load.force, (N, 1)), np.tile(load.point, (N, 1))
    xyz = np.array([s.xyz for s in truth.sites])

    def sites(T: np.ndarray) -> np.ndarray:
        return np.einsum("qij,kj->qki", T[:, :3, :3], xyz) + T[:, :3, 3][:, None]

    rigid = sites(chain_frames(truth, V).T_world_slot[truth.n_joints + 1])
    out = {}
    for what, geometry in (("true", truth), ("nominal", nominal)):
        model = replace(geometry, masses=a4_mass_table(), compliance=terms)
        hook = compliant_chain(model, V, g, F, P)
        assert hook is not None
        T = hook.frames(replace(truth, masses=model.masses, compliance=terms), V).T_world_slot
        out[what] = np.abs(sites(T[truth.n_joints + 1]) - exact).max() / INCH
    print(f"largest site deflection: {np.abs(exact - rigid).max() / INCH:.4f} in")
    print(f"first-order model, tau from the true geometry: {out['true']:.1e} in at most")
    print(f"first-order model, tau from the nominal geometry: {out['nominal']:.1e} in at most")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
