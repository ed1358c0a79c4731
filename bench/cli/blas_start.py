"""One BLAS thread from the start for the commands whose fits run on one.

``calbench calibrate`` and ``calbench identifiability`` run their fits on one
BLAS thread (:mod:`calib.static.threads`). OpenBLAS starts its other threads
when numpy loads it, and they spin for work for a while: 0.07-0.13 CPU-s per
process on the 2-core development machine, taken from whatever else runs
(0.1 s of wall time at 10,000 postures on a busy machine, docs/speed.md). For
these commands ``OPENBLAS_NUM_THREADS`` defaults to 1 before numpy is imported;
a value the user set is kept, and the fits limit BLAS to one thread anyway (through
threadpoolctl, which ``calbench calibrate`` skips when :func:`started_on_one_thread`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

__all__ = ["ONE_THREAD_COMMANDS", "one_blas_thread", "started_on_one_thread"]

#: sub-commands that do nothing but their fits with BLAS
ONE_THREAD_COMMANDS = ("calibrate", "identifiability")

#: :func:`one_blas_thread` found ``OPENBLAS_NUM_THREADS=1`` before numpy loaded
_STARTED_ON_ONE = False


def one_blas_thread(argv: Sequence[str]) -> bool:
    """Default ``OPENBLAS_NUM_THREADS`` to 1 when ``argv`` runs a one-thread command.

    Parameters
    ----------
    argv : sequence of str
        The process's arguments (``sys.argv``).

    Returns
    -------
    bool
        True when the default was set (numpy not loaded yet, the variable unset).
    """
    global _STARTED_ON_ONE
    if len(argv) < 2 or argv[1] not in ONE_THREAD_COMMANDS or "numpy" in sys.modules:
        return False
    if "OPENBLAS_NUM_THREADS" in os.environ:
        _STARTED_ON_ONE = os.environ["OPENBLAS_NUM_THREADS"] == "1"
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    _STARTED_ON_ONE = True
    return True


def started_on_one_thread() -> bool:
    """Whether numpy's BLAS runs on one thread since it loaded (no need to limit it).

    True when :func:`one_blas_thread` saw ``OPENBLAS_NUM_THREADS=1`` (its default or
    the user's) before numpy was imported, the variable still says so, threadpoolctl
    is not loaded (nothing in the process can have changed the count with it) and
    numpy's BLAS is OpenBLAS (which reads the variable when it loads).

    Returns
    -------
    bool
    """
    if not _STARTED_ON_ONE or os.environ.get("OPENBLAS_NUM_THREADS") != "1":
        return False
    if "threadpoolctl" in sys.modules:
        return False
    import numpy

    try:
        name = numpy.__config__.CONFIG["Build Dependencies"]["blas"]["name"]
    except (AttributeError, KeyError, TypeError):  # pragma: no cover - another numpy build
        return False
    return "openblas" in str(name).lower()
