"""What ``calbench calibrate`` cannot avoid at the same bits, against the five-SVD floor.

Run:  python benchmarks/calibrate_floor_parts.py [--postures 10000] [--repeat 7] [--record JSON]

Writes the A4 problem of :mod:`bench_calibrate_floor` (random postures, three
balls), then, in one fresh interpreter on one BLAS thread, times each part of a
calibration that its results fix (the same operands must reach the same numpy,
LAPACK and BLAS calls, in the same order), each the minimum over ``--repeat``
calls after a warm-up:

- the numbers' parse (numpy's ``loadtxt``, Python's correctly rounded ``dtoa``);
- the chain frames of six evaluations (N 4 x 4 BLAS products per joint);
- the blocked QR of the 38-column base-selection Jacobian and of the five
  24-column ones (LAPACK ``dgeqrf`` on 4,096-row blocks), their column norms and
  scaled copies, and the leverages' product;
- the Jacobian kernels as they are (twists and points, 38 columns once, 24 four
  times) beside one write of each Jacobian (the memory traffic they cannot go
  below in numpy);

and, as the floor, five ``np.linalg.svd(J, full_matrices=False)`` of the fit's
90,000 x 24 Jacobian. Then, each in fresh processes interleaved (byte code
cached, one BLAS thread): ``python -c "import numpy"``, the floor's process and
``calbench calibrate`` itself. The table is the account in docs/speed.md
("Session 21"); ``--record`` writes it with the ratios the README quotes
(``docs/speed/calibrate_floor_parts.json``, :func:`summary`).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "summary"]

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import sys, time
import numpy as np
from calib.io import read_measurements, read_model
from calib.io.measurements_csv import _simple_lines
from calib.kinematics.chain import chain_frames
from calib.kinematics.jacobian import parameter_twists, point_jacobian
from calib.static.base import select_base
from calib.static.linalg import (
    euclidean_column_norms, scaled_svd, scaled_triangular_factor, triangular_factor,
)
import io

folder, R = sys.argv[1], int(sys.argv[2])

def best(f):
    f()
    t = []
    for _ in range(R):
        a = time.perf_counter(); f(); t.append(time.perf_counter() - a)
    return min(t)

model = read_model(folder + "/model.toml")
data = read_measurements(folder + "/data.csv", model)
sel = select_base(model, data)
X38 = sel.jacobian
prob = sel.problem.with_estimate(sel.indices)
x = prob.initial()
Y24, X24 = prob.residuals_and_jacobian(x)
J = np.load(folder + "/J.npy")
text = open(folder + "/data.csv").read()
body = text[text.index("\n") + 1:]
k = len(text[: text.index("\n")].split(",")) - 2
mod, frames = prob._model_frames(x)
V = prob._posture_readings
S = {}

def parse():
    np.loadtxt(io.StringIO(body), delimiter=",", usecols=range(2, 2 + k), dtype=float,
               comments=None, quotechar=None, ndmin=2)
S["parse the numbers (loadtxt)"] = (best(parse), 1)
S["chain frames"] = (best(lambda: chain_frames(mod, V)), 6)
D38 = euclidean_column_norms(X38)
S["38 columns: norms"] = (best(lambda: euclidean_column_norms(X38)), 1)
S["38 columns: scaled blocked QR"] = (
    best(lambda: scaled_triangular_factor(X38, D38, D38 == 0)), 1)
D24 = euclidean_column_norms(X24)
S["24 columns: norms"] = (best(lambda: euclidean_column_norms(X24)), 5)
S["24 columns: scaled copy X / D"] = (best(lambda: X24 / D24), 5)
Xs = X24 / D24
S["24 columns: blocked QR"] = (best(lambda: triangular_factor(Xs)), 5)
svd = scaled_svd(X24, 1e-8)
def lev():
    svd.__dict__.pop("_leverages", None)
    svd.leverages()
S["leverages (product, row sums)"] = (best(lev), 1)
est38 = np.asarray(sel.problem.estimate)
est24 = np.asarray(prob.estimate)
q = prob._posture_index
pp = prob._pos_points
def kernels(est):
    tw = parameter_twists(mod, frames, est)
    point_jacobian(mod, frames, tw, est, q[pp], prob._pos_sites, selected=True,
                   site_index=prob._site_index[pp])
S["Jacobian kernels, 38 columns"] = (best(lambda: kernels(est38)), 1)
S["Jacobian kernels, 24 columns"] = (best(lambda: kernels(est24)), 4)
B38, B24 = np.empty_like(X38), np.empty_like(X24)
T38, T24 = np.empty((6, len(V), 38)), np.empty((6, len(V), 24))
def writes(B, T):
    np.multiply(X38 if B is B38 else X24, 1.0, out=B)
    T.fill(0.0)
S["one write of the Jacobian and its twists, 38"] = (best(lambda: writes(B38, T38)), 1)
S["one write of the Jacobian and its twists, 24"] = (best(lambda: writes(B24, T24)), 4)
S["floor: np.linalg.svd(J, full_matrices=False)"] = (
    best(lambda: np.linalg.svd(J, full_matrices=False)), 5)
print(repr({"shape": J.shape, **S}), file=sys.stderr)
"""


def _env(cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPATH=str(ROOT), PYTHONPYCACHEPREFIX=str(cache), OPENBLAS_NUM_THREADS="1")
    return env


def _wall(cmd: list[str], env: dict[str, str], cwd: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, check=True)
    return time.perf_counter() - t0


def summary(
    parts: dict[str, tuple[float, int]], start: float, processes: dict[str, float]
) -> dict[str, float]:
    """The account's totals and ratios to the floor's process [s, ratio].

    Parameters
    ----------
    parts : dict
        Label to (seconds per call, calls), as the child measures them.
    start : float
        ``python -c "import numpy"`` [s].
    processes : dict
        Wall time [s] of the floor's process and of ``calbench calibrate``.

    Returns
    -------
    dict
        ``fixed_s`` (the parts the results fix, with start-up), ``kernels_s``
        and ``kernel_writes_s`` (the Jacobian kernels and one write of their
        output), ``floor_s``, ``calibrate_s``, the ratios ``fixed``,
        ``fixed_and_kernels`` and ``fixed_and_writes`` to the floor, the
        ``python_level_s`` that calibrate spends beyond the fixed parts and its
        kernels, and ``left_s``, what 1.0x leaves for that work.
    """
    total = {k: t * n for k, (t, n) in parts.items()}
    fixed = start + sum(
        v for k, v in total.items() if not k.startswith(("floor", "Jacobian kernels", "one write"))
    )
    kernels = sum(v for k, v in total.items() if k.startswith("Jacobian kernels"))
    writes = sum(v for k, v in total.items() if k.startswith("one write"))
    floor, cal = processes["the floor's process (5 SVDs)"], processes["calbench calibrate"]
    return {
        "fixed_s": fixed,
        "kernels_s": kernels,
        "kernel_writes_s": writes,
        "floor_s": floor,
        "calibrate_s": cal,
        "fixed": fixed / floor,
        "fixed_and_kernels": (fixed + kernels) / floor,
        "fixed_and_writes": (fixed + writes) / floor,
        "python_level_s": cal - fixed - kernels,
        "left_s": floor - fixed - kernels,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--postures", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--record", type=Path, help="write the account as JSON")
    args = ap.parse_args()
    from bench_calibrate_floor import write_problem_apart  # this folder's, run as a script

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "problem"
        env = _env(Path(tmp) / "pycache")
        write_problem_apart(args.postures, folder)
        child = subprocess.run(
            [sys.executable, "-c", _CHILD, str(folder), str(args.repeat)],
            env=env,
            cwd=tmp,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        if child.returncode:
            raise SystemExit(child.stderr)
        parts = ast.literal_eval(child.stderr.strip().splitlines()[-1])
        svd = (
            "import numpy as np; J = np.load({!r}); "
            "[np.linalg.svd(J, full_matrices=False) for _ in range(5)]"
        ).format(str(folder / "J.npy"))
        cmds = {
            "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
            "the floor's process (5 SVDs)": [sys.executable, "-c", svd],
            "calbench calibrate": [
                sys.executable,
                "-m",
                "bench",
                "calibrate",
                str(folder / "model.toml"),
                str(folder / "data.csv"),
                "--out",
                str(Path(tmp) / "R.json"),
                "--quiet",
            ],
        }
        walls: dict[str, list[float]] = {k: [] for k in cmds}
        for r in range(args.repeat + 1):  # the first round compiles the byte code
            for label, cmd in cmds.items():
                t = _wall(cmd, env, Path(tmp))
                if r:
                    walls[label].append(t)
    shape = parts.pop("shape")
    print(
        f"load average (1 min) {os.getloadavg()[0]:.2f}; {args.postures} postures, "
        f"Jacobian {shape[0]} x {shape[1]}; minimum of {args.repeat}"
    )
    print(f"{'part':52s}{'each':>10s}{'calls':>6s}{'total':>10s}")
    fixed = 0.0
    for label, (t, n) in parts.items():
        print(f"{label:52s}{t * 1e3:8.1f} ms{n:6d}{t * n * 1e3:8.1f} ms")
        if not label.startswith(("floor", "Jacobian kernels", "one write")):
            fixed += t * n
    start = min(walls["python -c 'import numpy'"])
    print(f"{'start and import numpy (a process)':52s}{'':16s}{start * 1e3:8.1f} ms")
    print(
        f"{'sum of the fixed parts above, with start and import':52s}{'':16s}"
        f"{(fixed + start) * 1e3:8.1f} ms"
    )
    for label in cmds:
        print(f"{label + ' (process, wall)':52s}{'':16s}{min(walls[label]) * 1e3:8.1f} ms")
    processes = {k: min(v) for k, v in walls.items()}
    totals = summary(parts, start, processes)
    print(
        f"fixed parts {totals['fixed']:.2f}x the floor's process, with the Jacobian kernels "
        f"{totals['fixed_and_kernels']:.2f}x (with one write of their output instead "
        f"{totals['fixed_and_writes']:.2f}x); calibrate's Python-level work "
        f"{totals['python_level_s'] * 1e3:.0f} ms, 1.0x leaves {totals['left_s'] * 1e3:.0f} ms"
    )
    if args.record is not None:
        from calib.io.atomic import atomic_write_text

        record = {
            "format": "calbench-bench-calibrate-floor-parts/1",
            "postures": args.postures,
            "repeat": args.repeat,
            "load_average": os.getloadavg()[0],
            "parts": {k: {"each_s": t, "calls": n} for k, (t, n) in parts.items()},
            "start_s": start,
            "processes_s": processes,
            **totals,
        }
        atomic_write_text(args.record, json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
