"""Helpers shared by the ``calbench`` commands: exit codes, progress printers, path checks."""

from __future__ import annotations

import sys
import time

__all__ = ["EXIT_INPUT", "EXIT_NOT_CONVERGED", "EXIT_OK", "progress", "say"]

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INPUT = 0, 1, 2


def progress(quiet: bool, header: str = ""):
    """Per-iteration progress on stderr; ``header`` is printed with the first line.

    Printing it only then keeps input errors found before the first iteration
    a single line on stderr.
    """
    if quiet:
        return None
    t0 = time.perf_counter()

    def show(log):
        if log.iteration == 0 and header:
            print(header, file=sys.stderr)
        print(
            f"  iteration {log.iteration:2d}: SSQ = {log.ssq:.6g}  "
            f"({log.evaluations} evaluations, {time.perf_counter() - t0:.2f} s)",
            file=sys.stderr,
            flush=True,
        )

    return show


def say(quiet: bool):
    t0 = time.perf_counter()

    def say(msg):
        if not quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    return say
