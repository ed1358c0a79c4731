"""Where the time of one ``calbench calibrate`` process goes: wall-clock phases.

Run:  python benchmarks/calibrate_phases.py [--postures 10000] [--repeat 7] [--baseline TREE]

Writes the A4 problem of :mod:`bench_calibrate_floor` (random postures, three
balls), then runs ``calbench calibrate MODEL DATA --out RESULT.json --quiet`` in
fresh interpreters (with a byte-code cache, as that benchmark does), each
round this tree and, with ``--baseline``, another source tree, alternately.
Inside the child, functions are wrapped with wall-clock timers (every module
global that names the function is replaced, so calls through ``from ... import``
are timed too); the parent takes the process's wall time, so "start and exit"
is what the interpreter spends outside the script (start-up, ``site``, exit).
Printed per phase: the minimum over the rounds (the cost without the other
programs of a shared machine) and the median. Inclusive times: an indented
phase is part of the one above it; a function called several times is summed.
"""

from __future__ import annotations

import argparse
import ast
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["PHASES", "main"]

ROOT = Path(__file__).resolve().parents[1]

#: (label, module, attribute): the timed functions, outermost first
PHASES = (
    ("read the model", "calib.io.model_toml", "read_model"),
    ("read the data", "calib.io.measurements_csv", "read_measurements"),
    ("  check the text (plain lines, pattern)", "calib.io.measurements_csv", "_simple_lines"),
    ("  numbers, labels, the set", "calib.io.measurements_csv", "_numeric_set"),
    ("    the set's checks", "calib.static.measurements", "MeasurementSet.__post_init__"),
    ("select_base", "calib.static.base", "select_base"),
    ("  the problem (layout)", "calib.static.base", "fit_problem"),
    ("  analyze (38-column QR, SVD, groups)", "calib.static.identifiability", "analyze"),
    ("  structural determination", "calib.static.determined", "determination"),
    ("identify", "calib.static.identify", "identify"),
    ("  Marquardt", "calib.static.marquardt", "marquardt"),
    ("  screen, covariance, result", "calib.static.assemble", "assemble_result"),
    ("  outlier screen", "calib.static.screening", "screen"),
    ("(in both) Jacobian evaluations", "calib.static.residuals", "Problem.residuals_and_jacobian"),
    ("(in both) trial residuals", "calib.static.residuals", "Problem.residuals"),
    ("(in both) chain frames", "calib.kinematics.chain", "chain_frames"),
    ("(in both) parameter twists", "calib.kinematics.jacobian", "parameter_twists"),
    ("(in both) point kernel", "calib.kinematics.jacobian", "point_jacobian"),
    ("(in both) scaled_svd (QR, SVD of R)", "calib.static.linalg", "scaled_svd"),
    ("the printed tables", "calib.static.report", "estimates_table"),
    ("result record", "calib.static.results", "result_record"),
    ("JSON text", "calib.io.result_json", "json_text"),
    ("write the files (atomic)", "bench.cli.outputs", "Staged.commit"),
)

_CHILD = r"""
import sys, time
T0 = time.perf_counter()
try:  # the console script's first line, where the tree has it
    from bench.cli.blas_start import one_blas_thread
    one_blas_thread(["calbench", *sys.argv[2:]])
except ImportError:
    pass
import numpy
T1 = time.perf_counter()
import importlib
from bench.cli.main import main
import bench.cli.calibrate
for name in ("calib.io", "calib.static.base", "calib.static.identify", "calib.static.results",
             "calib.static.report", "calib.io.result_json", "bench.cli.outputs"):
    importlib.import_module(name)
T2 = time.perf_counter()
acc = {}
def timed(label, f):
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[label] = acc.get(label, 0.0) + time.perf_counter() - t
    return g
for label, mod, attr in PHASES:
    m = importlib.import_module(mod)
    owner, name = m, attr
    if "." in attr:
        owner, name = getattr(m, attr.split(".")[0]), attr.split(".")[1]
    f = getattr(owner, name)
    g = timed(label, f)
    setattr(owner, name, g)
    for other in list(sys.modules.values()):
        d = getattr(other, "__dict__", None)
        if d is not None and getattr(other, "__name__", "").startswith(("calib", "bench")):
            for k, v in list(d.items()):
                if v is f:
                    d[k] = g
t = time.perf_counter()
try:
    rc = main(sys.argv[2:])
finally:
    T3 = time.perf_counter()
    out = {"import numpy": T1 - T0, "other imports": T2 - T1, "main": T3 - t, **acc}
    print(repr(out), file=sys.stderr)
"""


def _child_code() -> str:
    return f"PHASES = {PHASES!r}\n" + _CHILD


def _run(tree: Path, argv: list[str], cache: Path, cwd: Path) -> dict[str, float]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.pop("OPENBLAS_NUM_THREADS", None)  # the environment's default, as calbench is run
    env.update(PYTHONPATH=str(tree), PYTHONPYCACHEPREFIX=str(cache))
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _child_code(), "x", *argv],
        env=env,
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise SystemExit(proc.stderr)
    rec = ast.literal_eval(proc.stderr.strip().splitlines()[-1])
    inside = rec["import numpy"] + rec["other imports"] + rec["main"]
    return {"process (wall)": wall, "start and exit": wall - inside, **rec}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--postures", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--baseline", type=Path, help="another source tree, run alternately")
    args = ap.parse_args()
    from bench_calibrate_floor import write_problem_apart  # this folder's, run as a script

    trees = {"this tree": ROOT}
    if args.baseline is not None:
        trees["baseline"] = args.baseline.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "problem"
        write_problem_apart(args.postures, folder)
        runs: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
        for k in range(args.repeat + 1):  # the first round compiles the byte code
            for name, tree in trees.items():
                argv = ["calibrate", str(folder / "model.toml"), str(folder / "data.csv")]
                argv += ["--out", str(Path(tmp) / f"R-{len(runs[name])}.json"), "--quiet"]
                rec = _run(tree, argv, Path(tmp) / f"pycache-{name}", Path(tmp))
                if k:
                    runs[name].append(rec)
    print(f"load average (1 min) {os.getloadavg()[0]:.2f}; {args.postures} postures")
    names = list(trees)
    print(f"{'phase':44s}" + "".join(f"{n + ' min':>16s}{'median':>9s}" for n in names))
    head = ["process (wall)", "start and exit", "import numpy", "other imports", "main"]
    for label in [*head, *(p[0] for p in PHASES)]:
        cells = []
        for n in names:
            v = [r.get(label, 0.0) * 1e3 for r in runs[n]]
            cells.append(f"{min(v):13.1f} ms{statistics.median(v):9.1f}")
        print(f"{label:44s}" + "".join(cells))


if __name__ == "__main__":
    main()
