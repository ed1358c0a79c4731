"""Running a study: serially, on an embedded Dask ``LocalCluster``, or on any Dask scheduler.

The tasks go to Dask distributed (:func:`distributed.Client.submit`, one
future per task, one thread per worker); finished tasks come back in any
order (:func:`distributed.as_completed`) and are written to the result
table as they arrive, so a killed study resumes from the table
(``resume=True``) without redoing a finished task. Results do not depend
on the order, the worker or the number of workers (seeds come from the task
coordinates, :mod:`bench.study.design`; BLAS runs one thread per task,
:mod:`bench.study.task`), so a serial run, one worker and N workers write
byte-identical ``results.csv``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from bench.study.design import Task, make_tasks
from bench.study.progress import StudyProgress
from bench.study.records import TaskOutcome
from bench.study.spec import StudySpec
from bench.study.store import StudyStore
from bench.study.task import run_task
from calib.errors import CalibInputError
from calib.io import atomic_write_text
from calib.version import code_version

__all__ = ["StudyRun", "check_tasks", "dask_config", "dask_settings", "run_study"]


@dataclass(frozen=True, eq=False)
class StudyRun:
    """What :func:`run_study` did.

    Attributes
    ----------
    spec : StudySpec
    tasks : list of Task
    outcomes : dict of int to TaskOutcome
        Every task of the study (this run's and earlier ones), by id.
    computed : int
        Tasks computed by this invocation.
    skipped : int
        Tasks found finished in the table (resume).
    failed : int
        Tasks whose ``error`` is set.
    wall_s : float
        Wall time of this invocation's tasks [s].
    files : tuple of Path
        Everything written into the output folder.
    """

    spec: StudySpec
    tasks: list[Task]
    outcomes: dict[int, TaskOutcome]
    computed: int
    skipped: int
    failed: int
    wall_s: float
    files: tuple[Path, ...]


def check_tasks(tasks: Sequence[Task]) -> None:
    """Refuse tasks that cannot run (robot, plan length, markers, selection) before any work."""
    seen = set()
    for t in tasks:
        key = json.dumps(sorted((k, str(v)) for k, v in t.settings.items()))
        if key in seen:
            continue
        seen.add(key)
        if t.kind == "static":
            from bench.study.static_task import check_static_task

            check_static_task(t)


def _serial(todo, store, prog) -> None:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        for t in todo:
            out = run_task(t)
            store.add(t, out)
            prog.update(failed=bool(out.error))


def dask_settings() -> dict[str, Any]:
    """Dask configuration for the embedded cluster's worker processes.

    Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_`` in each worker's environment;
    that fixes glibc's mmap threshold, so every numpy array above 128 KiB is
    mapped and zero-filled anew: study tasks (many mid-size arrays) ran 2-3x
    slower in a worker than in a plain loop on the development machine. The
    BLAS thread limits of the default stay; the statistical profiler, which
    takes the GIL every 10 ms, is off.

    Returns
    -------
    dict
        For ``dask.config.set``.
    """
    return {
        "distributed.nanny.pre-spawn-environ": {
            "OMP_NUM_THREADS": 1,
            "MKL_NUM_THREADS": 1,
            "OPENBLAS_NUM_THREADS": 1,
        },
        "distributed.worker.profile.enabled": False,
    }


def dask_config() -> contextlib.AbstractContextManager:
    """:func:`dask_settings` in force, with distributed's own defaults kept after it.

    ``distributed`` registers its configuration defaults when first imported.
    Imported inside ``dask.config.set``, those defaults land under keys the
    context created, and its exit deletes them: the next study of the same
    process then failed in ``LocalCluster`` (``KeyError`` in
    ``dask.config.get("distributed.comm.require-encryption")``). So it is
    imported first.

    Returns
    -------
    context manager
    """
    import dask
    import distributed  # noqa: F401  (its defaults, before the set below)

    return dask.config.set(dask_settings())


def _connect(scheduler: str, workers: int | None, processes: bool):
    from distributed import Client, LocalCluster

    if scheduler == "local":
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,  # not the workers' shutdown chatter
        )
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout="10s"), None
    except (OSError, TimeoutError, ValueError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise CalibInputError(f"--scheduler {scheduler}: cannot connect ({msg})") from None


def _distributed(todo, store, prog, client, digest: str) -> None:
    from distributed import as_completed

    by_key = {}
    futures = []
    for t in todo:
        f = client.submit(run_task, t, key=f"calbench-study-{digest[:12]}-{t.task_id}", pure=False)
        by_key[f.key] = t
        futures.append(f)
    try:
        for fut, out in as_completed(futures, with_results=True):
            store.add(by_key[fut.key], out)
            prog.update(failed=bool(out.error))
    finally:
        client.cancel(futures)


def run_study(
    spec: StudySpec,
    out: str | Path,
    *,
    scheduler: str = "local",
    workers: int | None = None,
    resume: bool = False,
    client: Any = None,
    processes: bool = True,
    stream: TextIO | None = sys.stderr,
    figures: bool = True,
) -> StudyRun:
    """Run (or resume) a study into a folder.

    Parameters
    ----------
    spec : StudySpec
    out : str or Path
        Output folder (created): ``study.sqlite``, ``results.csv``,
        ``estimates.csv``, ``timing.csv``, ``summary.csv``, ``summary.md``,
        ``covariance.csv`` (static studies with replicates), ``study.json``
        and the figures.
    scheduler : str
        ``"local"`` (an embedded ``LocalCluster`` of ``workers`` processes),
        ``"serial"`` (in this process, no Dask) or a scheduler address
        (``tcp://host:8786``).
    workers : int, optional
        Workers of the embedded cluster (default: the CPU count).
    resume : bool
        Continue the study stored in ``out``: finished tasks are not redone.
    client : distributed.Client, optional
        An existing client to use instead (not closed here).
    processes : bool
        Worker processes (True) or threads of this process for the embedded cluster.
    stream : file, optional
        Progress (stderr by default; None: silent).
    figures : bool
        Draw the figures.

    Returns
    -------
    StudyRun
    """
    tasks = make_tasks(spec)
    check_tasks(tasks)
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise CalibInputError(f"--out {folder}: not a folder")
    if not folder.parent.resolve().is_dir():
        raise CalibInputError(f"--out {folder}: its parent folder does not exist")
    db = folder / "study.sqlite"
    if db.exists() and not resume:
        raise CalibInputError(f"{db}: a study is already stored here (use --resume to continue it)")
    if resume and not db.exists():
        raise CalibInputError(f"{db}: --resume: no study stored here")
    # connect before anything is written: an unreachable scheduler leaves no folder behind
    cl, own = client, None
    stack = contextlib.ExitStack()
    if client is None and scheduler != "serial":
        stack.enter_context(dask_config())
        try:
            cl, own = _connect(scheduler, workers, processes)
        except BaseException:
            stack.close()
            raise
    try:
        folder.mkdir(exist_ok=True)
        store = StudyStore.open(db, spec, len(tasks), resume=resume)
        try:
            done = store.done()
            todo = [t for t in tasks if t.task_id not in done]
            store.start_run("client" if client is not None else scheduler, workers)
            prog = StudyProgress(len(tasks), len(done), stream=stream)
            if done:
                prog.say(
                    f"resuming: {len(done)} of {len(tasks)} tasks already done, {len(todo)} to run"
                )
            t0 = time.perf_counter()
            if todo and cl is None:
                _serial(todo, store, prog)
            elif todo:
                _distributed(todo, store, prog, cl, spec.digest)
            wall = time.perf_counter() - t0
            store.finish_run(len(todo), wall)
            runs = store.runs()
            outcomes = store.outcomes()
            files = list(store.export(folder))
        finally:
            store.close()
    finally:
        if client is None and cl is not None:
            cl.close()
            if own is not None:
                own.close()
        stack.close()
    files += _answers(spec, tasks, outcomes, folder, figures)
    failed = sum(1 for o in outcomes.values() if o.error)
    record = {
        "format": "calbench-study-run/1",
        "code_version": code_version(),
        "spec": spec.record(),
        "digest": spec.digest,
        "tasks": len(tasks),
        "computed": len(todo),
        "skipped": len(done),
        "failed": failed,
        "wall_s": wall,
        "runs": runs,
    }
    atomic_write_text(folder / "study.json", json.dumps(record, indent=2) + "\n")
    files.append(folder / "study.json")
    if failed:
        first = next(o for o in outcomes.values() if o.error)
        prog.say(f"{failed} task(s) failed; first: task {first.task_id}: {first.error}")
    return StudyRun(spec, tasks, outcomes, len(todo), len(done), failed, wall, tuple(files))


def _answers(spec, tasks, outcomes, folder: Path, figures: bool) -> list[Path]:
    from bench.study.summary import write_summary

    files = write_summary(spec, tasks, outcomes, folder)
    if spec.kind == "static" and spec.replicates >= 2:
        from bench.study.covariance import covariance_calibration, write_covariance

        write_covariance(covariance_calibration(tasks, outcomes), folder / "covariance.csv")
        files.append(folder / "covariance.csv")
    if figures:
        from bench.study.figures import study_figures

        files += study_figures(spec, tasks, outcomes, folder)
    return files
