"""Benchmark of calibration studies on Dask: throughput on 1 and 2 workers, scheduler overhead.

The same study tasks (the MuJoCo static lab, an optimal plan of 24 postures
chosen from 800 candidates, 30 held-out postures: about a second each on
the 2-core development machine) run

1. in a plain loop in this process (``bench.study.task.run_task``), the baseline;
2. on an embedded ``LocalCluster`` with 1 worker process, and
3. with 2 worker processes (one thread each),

with the study's Dask settings (:func:`bench.study.runner.dask_settings`),
each worker warmed up by one task first (imports, MuJoCo compile caches), so
the figures compare steady throughput. Printed: tasks per second of each,
the 2-worker / 1-worker ratio, and the scheduler's overhead per task,
``(T_1 worker - T_loop) / N``, relative to the mean task time.

    .venv/bin/python benchmarks/bench_study.py [--tasks N] [--rounds R]
"""

from __future__ import annotations

import argparse
import logging
import os
import time

import numpy as np

from bench.study.design import make_tasks
from bench.study.spec import parse_spec
from bench.study.task import run_task

SPEC = {
    "format": "calbench-study/1",
    "name": "bench",
    "seed": 1,
    "fixed": {"lab": "mujoco", "plan": "optimal", "n_postures": 24, "candidates": 800},
}


def _on_cluster(tasks, n_workers: int) -> tuple[float, float]:
    """Wall time of the tasks on a fresh cluster [s], and the sum of their own run times [s]."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    from bench.study.runner import dask_settings

    with (
        dask.config.set(dask_settings()),
        LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        # warm every worker with one task of its own
        warm = [
            client.submit(run_task, tasks[0], key=f"warm-{w}", workers=[w], pure=False)
            for w in client.scheduler_info()["workers"]
        ]
        client.gather(warm)
        t0 = time.perf_counter()
        futures = [client.submit(run_task, t, key=f"task-{t.task_id}", pure=False) for t in tasks]
        busy = 0.0
        for _fut, out in as_completed(futures, with_results=True):
            assert not out.error, out.error
            busy += out.time_s
        return time.perf_counter() - t0, busy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=24, help="tasks per measurement (default 24)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    args = ap.parse_args()
    spec = parse_spec({**SPEC, "replicates": args.tasks})
    tasks = make_tasks(spec)
    run_task(tasks[0])  # warm this process too
    n = len(tasks)
    loop, one, two, busy_loop, busy_one = [], [], [], [], []
    for _ in range(args.rounds):  # interleaved: the busy machine's load drifts
        t0 = time.perf_counter()
        outs = [run_task(t) for t in tasks]
        loop.append(time.perf_counter() - t0)
        busy_loop.append(sum(o.time_s for o in outs))
        assert not any(o.error for o in outs)
        w1, b1 = _on_cluster(tasks, 1)
        one.append(w1)
        busy_one.append(b1)
        two.append(_on_cluster(tasks, 2)[0])
        print(
            f"round {len(loop)}: loop {loop[-1]:.1f} s, 1 worker {one[-1]:.1f} s, "
            f"2 workers {two[-1]:.1f} s (load average {os.getloadavg()[0]:.1f})",
            flush=True,
        )
    t_loop, t1, t2 = (float(np.median(v)) for v in (loop, one, two))
    over = float(np.median([(b - a) / n for a, b in zip(loop, one, strict=True)]))
    # of that: the scheduler's own share (wall minus the tasks' run times on the worker)
    sched = float(np.median([(w - b) / n for w, b in zip(one, busy_one, strict=True)]))
    slow = float(np.median([b / a for a, b in zip(busy_loop, busy_one, strict=True)]))
    per = t_loop / n
    print(
        f"{n} tasks x {args.rounds} interleaved rounds (medians), mean task {per:.3f} s in a loop"
    )
    print(f"plain loop : {n / t_loop:6.3f} tasks/s ({t_loop:.1f} s)")
    print(f"1 worker   : {n / t1:6.3f} tasks/s ({t1:.1f} s)")
    print(f"2 workers  : {n / t2:6.3f} tasks/s ({t2:.1f} s), {t1 / t2:.2f}x the 1-worker rate")
    print(
        f"scheduler overhead per task (1 worker - loop): {over * 1e3:.1f} ms "
        f"= {100 * over / per:.1f} % of a task"
    )
    print(
        f"  of which Dask itself (1-worker wall - the tasks' own run times): {sched * 1e3:.1f} ms "
        f"= {100 * sched / per:.1f} %; the same tasks ran {slow:.2f}x as long in the worker"
    )


if __name__ == "__main__":
    main()
