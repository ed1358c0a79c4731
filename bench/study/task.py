"""The function every worker runs: one task in, one :class:`TaskOutcome` out.

BLAS is limited to one thread in the task's process, so a task's floating
point results do not depend on where it runs (a serial run in a process with
several BLAS threads and a Dask worker with one would otherwise round
differently), and a task that fails returns its error instead of stopping
the study (the error is recorded in the result table and reported).
"""

from __future__ import annotations

import time

from bench.study.design import Task
from bench.study.records import TaskOutcome

__all__ = ["run_task"]


def _one_blas_thread() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def run_task(task: Task) -> TaskOutcome:
    """Run one task of a study.

    Parameters
    ----------
    task : Task

    Returns
    -------
    TaskOutcome
        With ``error`` set (and no metrics) when the task raised.
    """
    _one_blas_thread()
    t0 = time.perf_counter()
    try:
        if task.kind == "static":
            from bench.study.static_task import run_static_task

            metrics, estimates = run_static_task(task)
        else:
            from bench.study.wear_task import run_wear_task

            metrics, estimates = run_wear_task(task), ()
    except Exception as e:  # recorded in the table, reported at the end
        msg = f"{type(e).__name__}: {e}".splitlines()[0]
        return TaskOutcome(task.task_id, None, (), time.perf_counter() - t0, msg)
    return TaskOutcome(task.task_id, metrics, estimates, time.perf_counter() - t0)
