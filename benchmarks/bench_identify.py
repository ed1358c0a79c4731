"""Benchmark: whole static identification vs scipy least_squares with FD Jacobian.

Run:  python benchmarks/bench_identify.py [--repeat N]

Problems: the A4 with every parameter perturbed, three CRD balls, 0.001 in
CMA noise; (a) the 36-posture plan, (b) 10,000 random postures. Both sides
estimate the same parameters (the automatic base set) from the same nominal
start. calbench's time covers everything `identify` does (base-set
selection, Marquardt with analytic derivatives, covariance, identifiability
at the solution, studentized residuals). Two scipy baselines, each
`least_squares(method="trf", jac="2-point", x_scale="jac")` alone:

- "scipy+vectorized": on calbench's own vectorized residual function (the
  strongest possible baseline: only the derivatives differ);
- "scipy+straightforward": on a plain residual function that multiplies the
  4x4 shape and joint matrices posture by posture, as a first
  implementation of the thesis' model would.

Ratios are baseline time / calbench time, measured in the same process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import least_squares

from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.static.synthetic import measure_sites, perturb, readings_for_postures
from calib.static.identify import identify
from calib.static.residuals import Problem
from calib.units import INCH


def problem(n_postures: int | None, seed: int = 1):
    rng = np.random.default_rng(seed)
    nominal = a4_nominal()
    truth = perturb(nominal, rng)
    theta = a4_posture_plan() if n_postures is None else a4_random_postures(rng, n_postures)
    data = measure_sites(truth, readings_for_postures(truth, theta), rng, noise=0.001 * INCH)
    return nominal, data


def straightforward_residuals(prob: Problem):
    """Residuals by explicit 4x4 products, one posture at a time."""
    from calib.kinematics.transforms import shape_transform

    model0 = prob.model
    _labels, index, readings = prob.data.postures()
    sites = [model0.site(s) for s in prob.data.site]
    measured = prob.data.position  # [m], as Problem.residuals

    def fun(x):
        m = model0.with_vector(prob.full_vector(x))
        S = [shape_transform(row) for row in m.shape]
        out = np.empty_like(measured)
        for q, V in enumerate(readings):
            theta = m.theta0 + m.k * V
            T = np.eye(4)
            frames = []
            for j, kind in enumerate(m.joints):
                J = np.eye(4)
                if kind == "R":
                    c, s = np.cos(theta[j]), np.sin(theta[j])
                    J[:2, :2] = [[c, -s], [s, c]]
                else:
                    J[2, 3] = theta[j]
                T = T @ S[j] @ J
                frames.append(T)
            frames.append(T @ S[-1])
            for i in np.flatnonzero(index == q):
                F = frames[sites[i].link - 1]
                out[i] = measured[i] - (F[:3, :3] @ sites[i].xyz + F[:3, 3])
        return out.ravel()

    return fun


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def run(label: str, n_postures: int | None, repeat: int) -> None:
    nominal, data = problem(n_postures)
    t_ours, res = best_of(lambda: identify(nominal, data), repeat)
    prob = Problem(nominal, data, res.estimated)
    x0 = prob.initial()
    line = (
        f"{label:28s} postures {prob.n_postures:6d} params {len(x0):3d}  "
        f"calbench {t_ours * 1e3:9.1f} ms (SSQ {res.statistics.ssq:.6g})"
    )
    for name, fun, reps in (
        ("scipy+vectorized", prob.residuals, repeat),
        ("scipy+straightforward", straightforward_residuals(prob), 1),
    ):
        t, ls = best_of(
            lambda f=fun: least_squares(f, x0, jac="2-point", method="trf", x_scale="jac"), reps
        )
        line += (
            f"\n    {name:22s} {t * 1e3:10.1f} ms (SSQ {float(ls.fun @ ls.fun):.6g})"
            f"  ratio {t / t_ours:7.1f}x"
        )
    print(line, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    args = ap.parse_args()
    run("A4, 36-posture plan", None, args.repeat)
    run("A4, 10,000 random postures", 10_000, max(1, args.repeat // 2))


if __name__ == "__main__":
    main()
