"""Benchmarks of the vibration lab.

Run:  python benchmarks/bench_vibration.py

1. Pipeline cost on top of physics: simulated seconds per wall second of one
   shaker test (``bench.vibration.shaker_test.run_test``: excitation, rollout,
   acquisition chain, robust FRF estimation, exact FRF) against raw
   ``mujoco.rollout`` stepping of the same model for the same number of
   steps, in the same process.
2. FRF estimation throughput: ``calib.frf.estimate.estimate_frf`` (periodic
   blocks) against a straightforward ``scipy.signal.csd``/``welch`` H1 with
   the same blocks (rectangular window, one period per segment, no overlap).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco import rollout
from scipy import signal

from bench.dynamics import modal_posture
from bench.robot.a4 import a4_nominal
from bench.vibration.rig import build_rig
from bench.vibration.shaker_test import Excitation, _state, linear_model, run_test
from calib.frf import estimate_frf


def pipeline() -> None:
    rig = build_rig(a4_nominal(), modal_posture())
    lin = linear_model(rig)
    exc = Excitation(period_s=4.0, n_periods=3, n_realizations=4)
    t0 = time.perf_counter()
    td = run_test(rig, exc, np.random.default_rng(0), lin=lin)
    wall = time.perf_counter() - t0
    n_per = td.skip_periods + exc.n_periods + 1
    nstep = n_per * exc.period * exc.decimation
    sim_s = exc.n_realizations * nstep * rig.model.opt.timestep
    ctrl = np.tile(rig.ctrl, (exc.n_realizations, nstep, 1))
    state0 = np.tile(_state(rig), (exc.n_realizations, 1))
    t0 = time.perf_counter()
    rollout.rollout(rig.model, [mujoco.MjData(rig.model)], state0, ctrl)
    raw = time.perf_counter() - t0
    print(
        f"shaker test: {sim_s:.0f} simulated s in {wall:.2f} s wall "
        f"({sim_s / wall:.0f} sim-s per s); raw rollout of the same steps {raw:.2f} s "
        f"({sim_s / raw:.0f} sim-s per s): pipeline/raw time ratio {wall / raw:.2f}"
    )


def estimation() -> None:
    rng = np.random.default_rng(1)
    fs, period, blocks, outs = 500.0, 2000, 24, 60
    f = rng.standard_normal(period * blocks)
    y = rng.standard_normal((outs, period * blocks))
    t0 = time.perf_counter()
    for _ in range(3):
        estimate_frf(f, y, fs, period=period)
    ours = (time.perf_counter() - t0) / 3
    t0 = time.perf_counter()
    for _ in range(3):
        kw = dict(fs=fs, window="boxcar", nperseg=period, noverlap=0, detrend=False)
        _, Gff = signal.welch(f, **kw)
        for k in range(outs):
            _, Gfy = signal.csd(f, y[k], **kw)
            _, Gyy = signal.welch(y[k], **kw)
            _ = Gfy / Gff, np.abs(Gfy) ** 2 / (Gff * Gyy)
    base = (time.perf_counter() - t0) / 3
    print(
        f"FRF estimation, {outs} outputs x {blocks} blocks of {period}: calib {ours * 1e3:.1f} ms, "
        f"scipy.signal.csd loop {base * 1e3:.1f} ms: {base / ours:.1f}x"
    )


if __name__ == "__main__":
    pipeline()
    estimation()
