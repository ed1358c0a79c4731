"""Benchmark: whole-process ``calbench calibrate`` against the SVD floor and start-up.

Run:  python benchmarks/bench_calibrate_floor.py [--repeat N] [--postures 1000,10000]
          [--baseline TREE] [--record JSON]

Each command runs in a fresh interpreter, the commands interleaved round by
round so that a busy machine slows them alike; the figure per command is the
median wall time over ``N`` rounds, with its peak resident memory
(``os.wait4``). Problems: the shipped A4 example (36 postures, three balls)
and the A4 with every parameter perturbed at 1,000 and 10,000 random
postures, three balls, 0.001 in CMA noise (written once to a temporary
folder by :func:`write_problem`).

- ``calibrate``: ``calbench calibrate MODEL DATA --out RESULT.json --quiet``
  (reading, automatic base set, identification, outlier screen, result file);
- ``5 SVDs``: a fresh python that loads the weighted Jacobian of the same fit
  (rows x estimated parameters, from a ``.npy`` file) and takes five thin
  SVDs of it with ``numpy.linalg.svd`` (the issue's floor: five Marquardt
  iterations, one factorization each), once with the environment's BLAS
  threads and once with ``OPENBLAS_NUM_THREADS=1``;
- ``import numpy, scipy.linalg``: the start-up baseline of a numpy program
  (and ``import numpy``, the SVD floor's own start-up).

Ratios: calibrate / 5 SVDs at each size; calibrate on the example / the
import baseline. Peak memory per row of the Jacobian shows that memory
grows linearly (the increase from 1,000 to 10,000 postures over the rows added).
Each ratio is given on wall time and on CPU time (user + system, from
``os.wait4``): on a busy machine a process also waits for a core, and the CPU
time is the work it did. The load average is printed with the figures.

Byte code: every command runs with Python's byte-code cache on, in a private
folder (``PYTHONPYCACHEPREFIX``; an inherited ``PYTHONDONTWRITEBYTECODE`` is
dropped), so that the warm-up round compiles the sources once and the timed
rounds start as an installed package does; without it each ``calbench`` run
would compile ``bench`` and ``calib`` again (0.2-0.4 s here), which numpy's
installed byte code never pays.

``--baseline TREE`` adds ``calbench calibrate`` of another source tree (a checkout of
an earlier commit, on ``PYTHONPATH``) to every round, so that before and after are
measured in the same run. ``--record JSON`` writes the figures
(docs/speed/calibrate_floor.json, which the README's paragraph states). Every command
starts in the benchmark's temporary folder, so that no source tree in the working
folder is imported ahead of ``PYTHONPATH``.

The honest floor is the one on one BLAS thread: ``calbench calibrate`` runs
its fits on one thread (:mod:`calib.static.threads`), and the whole command
with OpenBLAS started on one (:mod:`bench.cli.blas_start`), so the floor it is held
to must do the same arithmetic with the same resources; on this shared
2-core machine the SVDs with the default (two) threads are several times
slower than on one, which would flatter calibrate. Both are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["cached_bytecode_env", "main", "run_once", "write_problem", "write_problem_apart"]

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "bench" / "examples" / "a4"


def write_problem(
    n_postures: int | None, folder: Path, seed: int = 1
) -> tuple[Path, Path, tuple[int, int]]:
    """Model, data and the weighted Jacobian (``J.npy``) of an A4 problem.

    Parameters
    ----------
    n_postures : int or None
        Random postures; None for the shipped example (36 postures).
    folder : Path
        Where to write ``model.toml``, ``data.csv`` and ``J.npy``.
    seed : int
        Seed of the truth, the postures and the noise.

    Returns
    -------
    model, data : Path
        The files ``calbench calibrate`` reads.
    shape : (int, int)
        Rows and columns of the Jacobian.
    """
    from bench.robot.a4 import a4_nominal, a4_random_postures
    from bench.static.synthetic import measure_sites, perturb, readings_for_postures
    from calib.io import read_measurements, read_model, write_measurements, write_model
    from calib.static.base import select_base
    from calib.units import INCH

    folder.mkdir(parents=True, exist_ok=True)
    if n_postures is None:
        model_path, data_path = EXAMPLE / "model.toml", EXAMPLE / "data.csv"
    else:
        rng = np.random.default_rng(seed)
        nominal = a4_nominal()
        truth = perturb(nominal, rng)
        V = readings_for_postures(truth, a4_random_postures(rng, n_postures))
        data = measure_sites(truth, V, rng, noise=0.001 * INCH)
        model_path, data_path = folder / "model.toml", folder / "data.csv"
        write_model(nominal, model_path)
        write_measurements(data, nominal, data_path, float_format="%.8g")
    model = read_model(model_path)
    data = read_measurements(data_path, model)
    sel = select_base(model, data)
    prob = sel.problem.with_estimate(sel.indices)
    J = prob.jacobian(prob.initial()) * np.sqrt(prob.row_weights)[:, None]
    np.save(folder / "J.npy", J)
    return model_path, data_path, J.shape


def write_problem_apart(n_postures: int | None, folder: Path) -> None:
    """:func:`write_problem` in a child interpreter of this tree.

    The calling process stays small and imports nothing of the project, and so
    do the peaks of the ones it forks (Linux keeps a forked child's peak
    resident memory across exec).

    Parameters
    ----------
    n_postures : int or None
        Random postures; None for the shipped example.
    folder : Path
        Where the child writes ``model.toml``, ``data.csv`` and ``J.npy``.
    """
    subprocess.run(
        [sys.executable, __file__, "--write", str(n_postures or 0), str(folder)],
        check=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )


def run_once(
    cmd: list[str], env: dict[str, str] | None = None, cwd: Path | None = None
) -> tuple[float, float, float]:
    """Wall time [s], CPU time [s] and peak resident memory [MB] of one command.

    Parameters
    ----------
    cmd : list of str
        The command.
    env : dict, optional
        Its environment (default the current one).
    cwd : Path, optional
        Its working folder (default the current one).

    Returns
    -------
    (float, float, float)
        Wall time, user + system CPU time, peak resident memory.
    """
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, cwd=cwd)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0, 3):  # 3: not converged (still a full run)
        raise SystemExit(f"{' '.join(cmd)} failed with exit status {proc.returncode}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def cached_bytecode_env(folder: Path) -> dict[str, str]:
    """The environment with Python's byte-code cache on, in ``folder`` (module docstring).

    Parameters
    ----------
    folder : Path
        Where the cache goes (a temporary folder of the benchmark).

    Returns
    -------
    dict
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(folder)
    return env


def _calbench() -> list[str]:
    script = Path(sys.executable).with_name("calbench")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from bench.cli import main; sys.exit(main())"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="rounds (default 5)")
    ap.add_argument(
        "--postures", default="1000,10000", help="random posture counts (default 1000,10000)"
    )
    ap.add_argument(
        "--baseline", type=Path, help="also run calibrate from this source tree (before/after)"
    )
    ap.add_argument("--record", type=Path, help="write the figures to this JSON file")
    ap.add_argument("--write", nargs=2, metavar=("N", "DIR"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.write:
        write_problem(int(args.write[0]) or None, Path(args.write[1]))
        return
    sizes: list[int | None] = [None] + [int(s) for s in args.postures.split(",") if s]
    with tempfile.TemporaryDirectory() as tmp:
        env0 = cached_bytecode_env(Path(tmp) / "pycache")
        env1 = dict(env0, OPENBLAS_NUM_THREADS="1")
        envb = None
        if args.baseline is not None:
            envb = dict(env0, PYTHONPATH=str(args.baseline.resolve()))
            envb["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache-baseline")
        commands: dict[str, tuple[list[str], dict | None]] = {
            "import numpy, scipy.linalg": (
                [sys.executable, "-c", "import numpy, scipy.linalg"],
                env0,
            ),
            "import numpy": ([sys.executable, "-c", "import numpy"], env0),
        }
        rows: dict[str, int] = {}
        cols: dict[str, int] = {}
        for n in sizes:
            label = "36 (example)" if n is None else f"{n:,}"
            folder = Path(tmp) / (label.split()[0].replace(",", ""))
            write_problem_apart(n, folder)
            rows[label], cols[label] = np.load(folder / "J.npy", mmap_mode="r").shape
            model = EXAMPLE / "model.toml" if n is None else folder / "model.toml"
            data = EXAMPLE / "data.csv" if n is None else folder / "data.csv"
            out = folder / "RESULT.json"
            calibrate = [*_calbench(), "calibrate", str(model), str(data), "--quiet"]
            commands[f"calibrate {label}"] = ([*calibrate, "--out", str(out)], env0)
            if envb is not None:
                commands[f"calibrate {label}, baseline"] = (
                    [*calibrate, "--out", str(folder / "RESULT-baseline.json")],
                    envb,
                )
            svd = (
                "import numpy as np; J = np.load({!r}); "
                "[np.linalg.svd(J, full_matrices=False) for _ in range(5)]"
            ).format(str(folder / "J.npy"))
            commands[f"5 SVDs {label}"] = ([sys.executable, "-c", svd], env0)
            commands[f"5 SVDs {label}, 1 thread"] = ([sys.executable, "-c", svd], env1)
        for cmd, env in commands.values():  # warm the file cache
            run_once(cmd, env, Path(tmp))
        times: dict[str, list[float]] = {k: [] for k in commands}
        cpu: dict[str, list[float]] = {k: [] for k in commands}
        peak: dict[str, float] = {}
        load0 = os.getloadavg()[0]
        for _ in range(args.repeat):
            for label, (cmd, env) in commands.items():
                wall, used, mb = run_once(cmd, env, Path(tmp))
                times[label].append(wall)
                cpu[label].append(used)
                peak[label] = max(peak.get(label, 0.0), mb)
        load1 = os.getloadavg()[0]
    med = {k: statistics.median(v) for k, v in times.items()}
    cmed = {k: statistics.median(v) for k, v in cpu.items()}
    print(f"load average (1 min) {load0:.2f} at the start, {load1:.2f} at the end")
    print(f"{'command':40s} {'median':>9s} {'min':>9s} {'CPU':>9s} {'peak RSS':>9s}")
    for label in commands:
        print(
            f"{label:40s} {med[label]:8.3f}s {min(times[label]):8.3f}s {cmed[label]:8.3f}s "
            f"{peak[label]:7.1f}MB"
        )
    print()
    base = med["import numpy, scipy.linalg"]
    sizes_rec = []
    for label, nrows in rows.items():
        c = med[f"calibrate {label}"]
        one = f"5 SVDs {label}, 1 thread"
        sizes_rec.append(
            {
                "postures": label,
                "rows": nrows,
                "columns": cols[label],
                "floor_1_thread": c / med[one],
                "floor_1_thread_cpu": cmed[f"calibrate {label}"] / cmed[one],
                "floor_default_threads": c / med[f"5 SVDs {label}"],
                "import_numpy_scipy": c / base,
                **(
                    {"baseline": c / med[f"calibrate {label}, baseline"]}
                    if envb is not None
                    else {}
                ),
            }
        )
        if envb is not None:
            b = f"calibrate {label}, baseline"
            print(
                f"postures {label:13s}: calibrate / the baseline tree's = {c / med[b]:.2f} "
                f"(CPU {cmed[f'calibrate {label}'] / cmed[b]:.2f}); the baseline / 5 SVDs on "
                f"1 thread = {med[b] / med[one]:.2f}"
            )
        print(
            f"postures {label:13s} rows {nrows:6d}: calibrate / 5 SVDs on 1 BLAS thread "
            f"(the honest floor) = {c / med[one]:.2f} (CPU time "
            f"{cmed[f'calibrate {label}'] / cmed[one]:.2f}); with the "
            f"default threads {c / med[f'5 SVDs {label}']:.2f}; / import numpy, scipy.linalg "
            f"= {c / base:.2f}; / import numpy = {c / med['import numpy']:.2f}"
        )
    labels = list(rows)
    per_row = None
    if len(labels) >= 3:
        a, b = labels[-2], labels[-1]
        growth = (peak[f"calibrate {b}"] - peak[f"calibrate {a}"]) * 2**20
        per_row = growth / (rows[b] - rows[a])
        print(
            f"peak memory of calibrate from {a} to {b} postures: "
            f"{growth / (rows[b] - rows[a]):.0f} bytes per added Jacobian row "
            f"(one row of the Jacobian: {8 * cols[b]} bytes)"
        )
    if args.record is not None:
        record = {
            "format": "calbench-bench-calibrate-floor/1",
            "repeat": args.repeat,
            "load_average": [load0, load1],
            "baseline": str(args.baseline) if args.baseline is not None else None,
            "commands": {
                k: {
                    "median_s": med[k],
                    "min_s": min(times[k]),
                    "cpu_s": cmed[k],
                    "peak_mb": peak[k],
                }
                for k in commands
            },
            "sizes": sizes_rec,
            "peak_bytes_per_added_row": per_row,
        }
        args.record.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
