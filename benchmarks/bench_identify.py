"""Benchmark: whole static identification vs scipy least_squares on the same residuals.

Run:  python benchmarks/bench_identify.py [--repeat N] [--straightforward]

Problems: the A4 with every parameter perturbed, three CRD balls, 0.001 in
CMA noise; the 36-posture plan, 1,000 and 10,000 random postures. Both sides
estimate the same parameters (the automatic base set) from the same nominal
start. calbench's time covers everything `identify` does (Marquardt, the
outlier screen, covariance, identifiability at the solution, studentized
residuals; the base set is chosen once, outside the timing), with analytic
("exact") and central-difference ("numeric") derivatives, and with the BLAS
limit of :mod:`calib.static.threads` lifted to two threads (the machine's
cores) to show what the limit buys. Baselines, each
`least_squares(method="trf", x_scale="jac")` alone, on one BLAS thread:

- "scipy, exact": on calbench's own vectorized residuals and analytic
  Jacobian (only the solver differs);
- "scipy, 2-point": the same residuals, scipy's finite differences;
- "scipy, straightforward" (36 postures, or every size with
  ``--straightforward``): a plain residual function that multiplies the 4x4
  shape and joint matrices posture by posture, as a first implementation of
  the thesis' model would, with finite differences.

Ratios are baseline time / calbench exact time, measured in the same process;
time per posture and the growth exponent ``log(t_10k / t_1k) / log(10)``
(1 = linear in the postures) are printed for each column.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

import calib.static.threads as fit_threads
from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.static.synthetic import measure_sites, perturb, readings_for_postures
from calib.static.base import select_base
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


def _two_threads(fn):
    def run():
        limit, fit_threads.FIT_THREADS = fit_threads.FIT_THREADS, None
        try:
            with threadpool_limits(2, user_api="blas"):
                return fn()
        finally:
            fit_threads.FIT_THREADS = limit

    return run


def run(n_postures: int | None, repeat: int, straightforward: bool) -> dict[str, float]:
    nominal, data = problem(n_postures)
    # the selection without its evaluation at the start: identify evaluates the residuals
    # and the Jacobian there itself, as scipy does (calbench calibrate reuses them)
    sel = replace(select_base(nominal, data), residuals=None)
    prob = Problem(nominal, data, sel.indices)
    x0 = prob.initial()
    times: dict[str, float] = {}
    ssq: dict[str, float] = {}
    for name, fn in (
        ("calbench exact", lambda: identify(nominal, data, params=sel)),
        ("calbench numeric", lambda: identify(nominal, data, params=sel, jacobian="numeric")),
        ("calbench exact, 2 threads", _two_threads(lambda: identify(nominal, data, params=sel))),
    ):
        times[name], res = best_of(fn, repeat)
        ssq[name] = res.statistics.ssq  # type: ignore[attr-defined]
    baselines = [
        ("scipy exact", prob.residuals, lambda x: -prob.jacobian(x), repeat),
        ("scipy 2-point", prob.residuals, "2-point", repeat),
    ]
    if straightforward or n_postures is None:
        baselines.append(("scipy straightforward", straightforward_residuals(prob), "2-point", 1))
    for name, fun, jac, reps in baselines:
        with threadpool_limits(1, user_api="blas"):
            times[name], ls = best_of(
                lambda f=fun, j=jac: least_squares(f, x0, jac=j, method="trf", x_scale="jac"), reps
            )
        ssq[name] = float(ls.fun @ ls.fun)  # type: ignore[attr-defined]
    ours = times["calbench exact"]
    print(f"A4, {prob.n_postures} postures, {len(x0)} parameters, {prob.n_residuals} residuals")
    for name, t in times.items():
        print(
            f"    {name:26s} {t * 1e3:10.1f} ms  {t / prob.n_postures * 1e3:8.4f} ms/posture"
            f"  ratio {t / ours:6.2f}x  (SSQ {ssq[name]:.6g})"
        )
    sys.stdout.flush()
    return {k: v / prob.n_postures for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    ap.add_argument(
        "--straightforward", action="store_true", help="the per-posture baseline at every size"
    )
    args = ap.parse_args()
    run(None, args.repeat, True)
    per_1k = run(1_000, args.repeat, args.straightforward)
    per_10k = run(10_000, max(1, args.repeat // 2), args.straightforward)
    print("growth exponent of the time, 1,000 -> 10,000 postures (1 = linear):")
    for name in per_10k:
        if name in per_1k:
            print(f"    {name:26s} {1 + np.log10(per_10k[name] / per_1k[name]):5.2f}")


if __name__ == "__main__":
    main()
