"""Benchmarks of the vibration lab.

Run:  python benchmarks/bench_vibration.py [--repeat N] [--baseline SRC]

1. Simulation at MuJoCo's rate (issue 13): the modal test's two references
   (orientations D and C, 20 triaxial accelerometers, the default
   excitation) and the 12-posture data collection run, each shaker test
   (``bench.vibration.shaker_test.run_test``: excitation, rollout, acquisition
   chain, robust FRF estimation, exact FRF; for the 12 postures also the
   linearization, as ``collection_run`` does) against a raw
   ``mujoco.rollout`` of the same model, initial state and number of steps,
   in the same process, interleaved test / raw. CPU time of the process
   (user + system; wall time beside it, the machine being shared) summed over
   the tests; the ratio is the median over ``--repeat`` passes.
   With ``--baseline SRC`` (another source tree, e.g. ``git archive 0b7e9b0 |
   tar -x -C /tmp/base``) the modal test's case alone runs in fresh
   interpreters of this tree and of that one, alternating (``--repeat``
   pairs, the order swapped every pair): each tree's test / raw ratio and
   the ratio of the two trees' test CPU times (median over the pairs), so
   that a change of the lab's sensors counts, not only what the test adds
   around its own model's rollout.
2. FRF estimation throughput: ``calib.frf.estimate.estimate_frf`` against
   ``scipy.signal.welch``/``csd`` vectorized over the outputs (one call each
   for the force, the responses and the cross-spectra, then H1 and the
   coherence) on the same data: periodic blocks (rectangular window, one
   period per segment, no overlap) and Welch segments (Hann, 50 % overlap);
   CPU time, interleaved, median ratio (``--frf-only`` runs only this part,
   ``--write-frf JSON`` saves it: docs/speed/frf.json, which the README's
   sentence is checked against by tests/test_stages.py).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout
from scipy import signal

from bench.dynamics import modal_posture
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.vibration.experiments import COLLECTION_POSTURES
from bench.vibration.fir import compiled
from bench.vibration.modal_test import MODAL_ORIENTATIONS
from bench.vibration.rig import EE_ACCELEROMETER, MODAL_LOCATIONS, build_rig
from bench.vibration.shaker_test import Excitation, _state, linear_model, rollout_model, run_test
from calib.frf import estimate_frf


def _clock() -> np.ndarray:
    t = os.times()
    return np.array([t.user + t.system, time.perf_counter()])


def _raw(rig, exc: Excitation, skip: int) -> np.ndarray:
    """CPU and wall time of a raw rollout of the test's model, state and steps.

    The model the test rolls out (``rollout_model``: collision detection off where nothing can
    collide), so that the ratio counts what the test adds around the same simulation.
    """
    nstep = (skip + exc.n_periods + 1) * exc.period * exc.decimation
    ctrl = np.tile(rig.ctrl, (exc.n_realizations, nstep, 1))
    state0 = np.tile(_state(rig), (exc.n_realizations, 1))
    m = rollout_model(rig.model)
    c0 = _clock()
    rollout.rollout(m, [mujoco.MjData(m)], state0, ctrl)
    return _clock() - c0


def _pass(rigs, lins, exc: Excitation, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """One pass: each test then its raw rollout; (test, raw) [cpu s, wall s], simulated s."""
    rng = np.random.default_rng(seed)
    test, raw, sim = np.zeros(2), np.zeros(2), 0.0
    for rig, lin in zip(rigs, lins, strict=True):
        c0 = _clock()
        td = run_test(rig, exc, rng, lin=lin if lin is not None else linear_model(rig))
        test += _clock() - c0
        raw += _raw(rig, exc, td.skip_periods)
        n_per = td.skip_periods + exc.n_periods + 1
        sim += exc.n_realizations * n_per * exc.period * exc.decimation * rig.model.opt.timestep
        del td
    return test, raw, sim


def simulation(repeat: int) -> None:
    model = a4_nominal()
    exc = Excitation()
    modal = [
        build_rig(model, modal_posture(), orientation=o, accelerometers=MODAL_LOCATIONS)
        for o in MODAL_ORIENTATIONS
    ]
    plan = a4_posture_plan()
    postures = [
        build_rig(model, plan[k - 1], orientation="A", accelerometers=EE_ACCELEROMETER)
        for k in COLLECTION_POSTURES
    ]
    # warm-up: imports, the FIR kernels' compilation cache
    small = Excitation(period_s=1.0, n_periods=2, n_realizations=2, skip_tol=0.5)
    _pass(modal[:1] + postures[:1], [None, None], small, 0)
    cases = (
        ("modal test, references " + ", ".join(MODAL_ORIENTATIONS), modal, True),
        (f"{len(postures)}-posture shaker test", postures, False),
    )
    print(f"compiled FIR: {compiled()}")
    for label, rigs, pre_linearized in cases:
        lins = [linear_model(r) if pre_linearized else None for r in rigs]
        runs = [_pass(rigs, lins, exc, seed) for seed in range(repeat)]
        ratio_cpu = np.median([t[0] / r[0] for t, r, _ in runs])
        ratio_wall = np.median([t[1] / r[1] for t, r, _ in runs])
        t, r, sim = runs[int(np.argsort([t[0] / r[0] for t, r, _ in runs])[len(runs) // 2])]
        print(
            f"{label}: {sim:.0f} simulated s; test {t[0]:.2f} s CPU ({t[1]:.2f} s wall), "
            f"raw rollout {r[0]:.2f} s CPU ({r[1]:.2f} s wall): "
            f"test/raw {ratio_cpu:.2f}x CPU, {ratio_wall:.2f}x wall "
            f"(median of {repeat})"
        )


_MODAL_PASS = r"""
import json, sys
sys.path.insert(0, sys.argv[1] + "/benchmarks")
import bench_vibration as bv
from bench.dynamics import modal_posture
from bench.robot.a4 import a4_nominal
from bench.vibration.modal_test import MODAL_ORIENTATIONS
from bench.vibration.rig import MODAL_LOCATIONS, build_rig
from bench.vibration.shaker_test import Excitation, linear_model
rigs = [
    build_rig(a4_nominal(), modal_posture(), orientation=o, accelerometers=MODAL_LOCATIONS)
    for o in MODAL_ORIENTATIONS
]
lins = [linear_model(r) for r in rigs]
small = Excitation(period_s=1.0, n_periods=2, n_realizations=2, skip_tol=0.5)
bv._pass(rigs[:1], [None], small, 0)
t, r, _ = bv._pass(rigs, lins, Excitation(), int(sys.argv[2]))
print(json.dumps([float(t[0]), float(r[0])]))
"""


def side_by_side(baseline: Path, repeat: int) -> None:
    """The modal test's case in this tree and in ``baseline``, alternating fresh interpreters."""
    trees = {"this tree": Path(__file__).resolve().parents[1], "baseline": baseline.resolve()}
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
    for i in range(repeat):
        for name in list(trees) if i % 2 == 0 else list(trees)[::-1]:
            env = dict(os.environ, PYTHONPATH=str(trees[name]), OPENBLAS_NUM_THREADS="1")
            out = subprocess.run(
                [sys.executable, "-c", _MODAL_PASS, str(trees[name]), str(i)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            t, r = json.loads(out.stdout.strip().splitlines()[-1])
            runs[name].append((t, r))
    ratios = {k: float(np.median([t / r for t, r in v])) for k, v in runs.items()}
    over = float(np.median([a[0] / b[0] for a, b in zip(*runs.values(), strict=True)]))
    print(
        f"modal test side by side with {baseline} ({repeat} pairs, alternating): this tree "
        f"test/raw {ratios['this tree']:.3f}x CPU, the baseline {ratios['baseline']:.3f}x; "
        f"this tree's test / the baseline's test {over:.3f}x CPU (medians; load average "
        f"{os.getloadavg()[0]:.1f})"
    )


def _scipy_spectra(f: np.ndarray, y: np.ndarray, **kw) -> tuple[np.ndarray, ...]:
    """H1 and coherence from scipy's welch/csd, vectorized over the outputs (no Python loop)."""
    _, Gff = signal.welch(f, **kw)
    _, Gyy = signal.welch(y, axis=-1, **kw)
    _, Gfy = signal.csd(f[None], y, axis=-1, **kw)
    return Gfy / Gff, np.abs(Gfy) ** 2 / (Gff * Gyy)


def estimation(repeat: int) -> dict:
    """calib.estimate_frf against scipy.signal.welch/csd on the same data, interleaved."""
    rng = np.random.default_rng(1)
    fs, period, blocks, outs = 500.0, 2000, 24, 60
    f = rng.standard_normal(period * blocks)
    y = rng.standard_normal((outs, period * blocks))
    cases = (
        (
            f"periodic blocks ({outs} outputs x {blocks} blocks of {period})",
            dict(period=period),
            dict(fs=fs, window="boxcar", nperseg=period, noverlap=0, detrend=False),
        ),
        (
            f"Welch segments ({outs} outputs, Hann, 2048 samples, 50 % overlap)",
            dict(nperseg=2048, overlap=0.5),
            dict(fs=fs, window="hann", nperseg=2048, noverlap=1024, detrend=False),
        ),
    )
    record = {"format": "calbench-bench-frf/1", "repeat": repeat, "cases": []}
    for label, ours_kw, scipy_kw in cases:
        estimate_frf(f, y, fs, **ours_kw)  # warm-up
        _scipy_spectra(f, y, **scipy_kw)
        ratios, t_ours, t_scipy = [], [], []
        for _ in range(repeat):
            c0 = time.process_time()
            estimate_frf(f, y, fs, **ours_kw)
            a = time.process_time() - c0
            c0 = time.process_time()
            _scipy_spectra(f, y, **scipy_kw)
            b = time.process_time() - c0
            ratios.append(b / a)
            t_ours.append(a)
            t_scipy.append(b)
        print(
            f"FRF estimation, {label}: calib {np.median(t_ours) * 1e3:.1f} ms, "
            f"scipy.signal welch/csd (vectorized) {np.median(t_scipy) * 1e3:.1f} ms: "
            f"{np.median(ratios):.1f}x (CPU, median of {repeat})"
        )
        record["cases"].append(
            {
                "case": label.split(" (")[0],
                "calib_ms": float(np.median(t_ours) * 1e3),
                "scipy_ms": float(np.median(t_scipy) * 1e3),
                "ratio": float(np.median(ratios)),
            }
        )
    return record


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="passes per case (median ratio)")
    ap.add_argument("--frf-only", action="store_true", help="only the FRF estimation part")
    ap.add_argument("--write-frf", type=Path, help="write the FRF estimation figures (JSON)")
    ap.add_argument("--baseline", type=Path, help="another source tree: the modal test beside it")
    args = ap.parse_args()
    if args.baseline is not None:
        side_by_side(args.baseline, args.repeat)
        raise SystemExit(0)
    if not args.frf_only:
        simulation(args.repeat)
    frf = estimation(max(args.repeat, 9))
    if args.write_frf is not None:
        args.write_frf.parent.mkdir(parents=True, exist_ok=True)
        args.write_frf.write_text(json.dumps(frf, indent=2) + "\n")
