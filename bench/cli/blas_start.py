"""One BLAS thread from the start for the commands whose fits run on one.

``calbench calibrate`` and ``calbench identifiability`` run their fits on one
BLAS thread (:mod:`calib.static.threads`). OpenBLAS starts its other threads
when numpy loads it, and they spin for work for a while: 0.07-0.13 CPU-s per
process on the 2-core development machine, taken from whatever else runs
(0.1 s of wall time at 10,000 postures on a busy machine, docs/speed.md). For
these commands ``OPENBLAS_NUM_THREADS`` defaults to 1 before numpy is imported;
a value the user set is kept, and the fits limit BLAS to one thread anyway.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

__all__ = ["ONE_THREAD_COMMANDS", "one_blas_thread"]

#: sub-commands that do nothing but their fits with BLAS
ONE_THREAD_COMMANDS = ("calibrate", "identifiability")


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
    if len(argv) < 2 or argv[1] not in ONE_THREAD_COMMANDS or "numpy" in sys.modules:
        return False
    if "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return True
