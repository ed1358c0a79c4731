"""Benchmark of the main job: ``calbench run`` whole-process, CPU time per stage.

Run:  python benchmarks/bench_run.py [--repeat N] [--baseline SRC] [--write JSON]

Each repeat runs ``python -m bench run --out DIR --quiet`` (the embedded
default, seed 20261212) in a fresh interpreter and takes

- the whole process's CPU time (user + system of the child, ``getrusage``),
  its wall time, and
- the per-stage CPU and wall times the run itself writes to ``timing.json``
  (:class:`bench.stages.StageClock`), with the CPU time spent inside MuJoCo's
  ``rollout`` in each stage: the simulation floor no change of the pipeline
  can go below without simulating fewer steps (which would change the files).

The machine is shared, so the CPU time of the same work moves with the load:
the ratio of the whole process to its own rollout time (both measured in the
same process) is the figure that is comparable between runs. With
``--baseline SRC`` (another source tree, e.g. ``git worktree add /tmp/base
f5073ef``) each repeat also runs that tree's ``calbench run`` right after
this one's (before it in odd repeats), and the ratio of the two CPU times is reported (median over
repeats); ``--keep DIR`` keeps the folders (``DIR/this-K``,
``DIR/baseline-K``) for ``tools/compare_runs.py``. ``--write`` saves the
medians as JSON (the README's figures are checked against it by
tests/test_stages.py).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(src: Path, work: Path, keep: Path) -> dict:
    """One whole-process ``calbench run`` of the tree ``src`` in ``work/run``, moved to ``keep``.

    Every tree runs in the same folder: the history store records the absolute
    paths of the raw files and summary.json the store's, so that two trees'
    folders can then be compared byte for byte (tools/compare_runs.py).
    """
    env = dict(os.environ, PYTHONPATH=str(src))
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    out = work / "run"
    shutil.rmtree(out, ignore_errors=True)
    c0, w0 = _child_cpu(), time.perf_counter()
    # from a neutral folder: `python -m` puts the working folder before PYTHONPATH, so run
    # from a source tree it would import that tree's bench for the baseline too
    subprocess.run(
        [sys.executable, "-m", "bench", "run", "--out", str(out), "--quiet"],
        check=True,
        env=env,
        cwd=work,
        stdout=subprocess.DEVNULL,
    )
    cpu, wall = _child_cpu() - c0, time.perf_counter() - w0
    timing = json.loads((out / "timing.json").read_text())
    shutil.rmtree(keep, ignore_errors=True)
    out.rename(keep)
    return {"process_cpu_s": cpu, "process_wall_s": wall, "timing": timing}


def _median_stages(runs: list[dict]) -> list[dict]:
    names = [s["name"] for s in runs[0]["timing"]["stages"]]
    out = []
    for k, name in enumerate(names):
        col = [r["timing"]["stages"][k] for r in runs]
        out.append(
            {
                "name": name,
                **{
                    key: float(np.median([c[key] for c in col]))
                    for key in ("cpu_s", "wall_s", "rollout_cpu_s")
                },
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="whole-process runs (medians)")
    ap.add_argument("--baseline", type=Path, help="another source tree, run interleaved")
    ap.add_argument("--keep", type=Path, help="keep the run folders here")
    ap.add_argument("--write", type=Path, help="write the medians to this JSON file")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_run_")) if args.keep is None else args.keep
    work.mkdir(parents=True, exist_ok=True)
    ours, base = [], []
    load = []
    for k in range(args.repeat):
        load.append(os.getloadavg()[0])
        # alternate which tree goes first, so that a trend of the load cancels in the medians
        if args.baseline is not None and k % 2:
            base.append(run_once(args.baseline.resolve(), work, work / f"baseline-{k}"))
        ours.append(run_once(ROOT, work, work / f"this-{k}"))
        if args.baseline is not None and not k % 2:
            base.append(run_once(args.baseline.resolve(), work, work / f"baseline-{k}"))
        load.append(os.getloadavg()[0])
    stages = _median_stages(ours)
    cpu = float(np.median([r["process_cpu_s"] for r in ours]))
    wall = float(np.median([r["process_wall_s"] for r in ours]))
    rollout = float(np.median([r["timing"]["rollout_cpu_s"] for r in ours]))
    in_run = float(np.median([r["timing"]["cpu_s"] for r in ours]))
    print(f"calbench run (embedded default), median of {args.repeat}:")
    print("| stage | CPU [s] | of which MuJoCo rollout [s] | wall [s] |")
    print("| --- | --- | --- | --- |")
    for s in stages:
        print(f"| {s['name']} | {s['cpu_s']:.1f} | {s['rollout_cpu_s']:.1f} | {s['wall_s']:.1f} |")
    print(
        f"whole process: {cpu:.1f} s CPU ({wall:.1f} s wall), of which run_all {in_run:.1f} s "
        f"and MuJoCo's rollout {rollout:.1f} s: {cpu / rollout:.2f}x the simulation floor "
        f"(load average {min(load):.1f}-{max(load):.1f} on {os.cpu_count()} cores)"
    )
    record = {
        "format": "calbench-bench-run/1",
        "date": datetime.now(UTC).strftime("%Y-%m-%d"),
        "repeat": args.repeat,
        "load_average": [min(load), max(load)],
        "process_cpu_s": cpu,
        "process_wall_s": wall,
        "run_cpu_s": in_run,
        "rollout_cpu_s": rollout,
        "stages": stages,
    }
    if base:
        bcpu = [r["process_cpu_s"] for r in base]
        ratio = float(np.median([o["process_cpu_s"] / b for o, b in zip(ours, bcpu, strict=True)]))
        print(f"baseline {args.baseline}: {np.median(bcpu):.1f} s CPU; this tree / it {ratio:.2f}x")
        record |= {"baseline_cpu_s": float(np.median(bcpu)), "over_baseline": ratio}
    if args.write is not None:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {args.write}")
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
