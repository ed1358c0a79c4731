"""Benchmark: calbench's identification of an imported 7-axis arm vs the independent reference fit.

Run:  python benchmarks/bench_lab.py [--repeat N]

Problem: the shipped Panda (bench/examples/robots/panda.urdf), every joint
origin, the base and tool placements and the offsets perturbed
(bench.lab.perturb.Spreads defaults), three markers, laser tracker, 60
postures, measured by MuJoCo's URDF compiler (bench.lab.truth). Both fits start
from the nominal robot:

- calbench: ``identify`` with the automatic base set and the declared noise
  (base-set selection, Marquardt with analytic derivatives, covariance,
  identifiability, studentized residuals);
- reference: ``bench.lab.reference.fit_reference``, scipy's MINPACK
  Levenberg-Marquardt with finite differences on the URDF's joint origins,
  offsets and tool placement (numpy forward kinematics).

Printed: best-of-N wall times, their ratio (reference / calbench, same
process) and both held-out RMS errors against the exact positions.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bench.examples import ROBOTS_DIR
from bench.lab.instruments import Tracker
from bench.lab.perturb import Spreads, TrueRobot, perturb_robot
from bench.lab.reference import fit_reference, predict_markers
from bench.lab.run import import_robot, measurement_set, sample_postures
from bench.lab.truth import Marker, TruthSimulator
from bench.lab.urdf_chain import read_chain
from calib.static.identify import identify
from calib.static.noise import NoiseModel
from calib.static.results import position_errors

MARKERS = (
    Marker("m1", np.array([0.06, 0.0, 0.02])),
    Marker("m2", np.array([0.0, 0.05, 0.03])),
    Marker("m3", np.array([-0.04, -0.03, 0.07])),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    path, tip = ROBOTS_DIR / "panda.urdf", "panda_link8"
    chain = read_chain(path, tip)
    rng = np.random.default_rng(1)
    robot = perturb_robot(chain, rng, Spreads())
    sim = TruthSimulator(robot, MARKERS)
    tracker = Tracker()
    V, V_h = sample_postures(chain, rng, 60), sample_postures(chain, rng, 30)
    P, P_h = sim.positions(V), sim.positions(V_h)
    meas = tracker.read(P.reshape(-1, 3), rng).reshape(P.shape)
    w = tracker.weights(P.reshape(-1, 3)).reshape(P.shape[:2])
    nominal = import_robot(path, tip, MARKERS)
    data = measurement_set(V, meas, MARKERS, w)
    noise = NoiseModel(position=tracker.sigma0)

    t_cal, t_ref = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = identify(nominal, data, noise=noise)
        t_cal.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = fit_reference(TrueRobot.nominal(chain), MARKERS, V, meas, w)
        t_ref.append(time.perf_counter() - t0)
    e_cal = position_errors(res.model, measurement_set(V_h, P_h, MARKERS, None))
    e_ref = np.linalg.norm(predict_markers(ref.robot, MARKERS, V_h) - P_h, axis=2)
    a, b = min(t_cal), min(t_ref)
    print(f"calbench identify: {a:.3f} s, {len(res.estimated)} parameters (base set)")
    print(f"reference fit:     {b:.3f} s, {ref.n_unknowns} unknowns, {ref.nfev} evaluations")
    print(f"ratio reference / calbench: {b / a:.1f}x")
    rms = [float(np.sqrt(np.mean(e**2))) * 1e3 for e in (e_cal, e_ref)]
    print(f"held-out RMS: calbench {rms[0]:.4f} mm, reference {rms[1]:.4f} mm")


if __name__ == "__main__":
    main()
