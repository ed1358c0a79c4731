"""Progress of a whole study on stderr: tasks done / total, rate, ETA."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["StudyProgress"]


class StudyProgress:
    """Prints ``study: 120/360 tasks (33 %), 4.1 tasks/s, ETA 58 s`` at most every ``interval`` s.

    The rate counts the tasks finished in this invocation only (a resumed
    study's earlier tasks cost nothing now).

    Parameters
    ----------
    total : int
        Tasks in the study.
    done : int
        Tasks already finished (resume).
    stream : file, optional
        Default ``sys.stderr``; None prints nothing.
    interval : float
        Seconds between lines (the last line is always printed).
    """

    def __init__(
        self,
        total: int,
        done: int = 0,
        *,
        stream: TextIO | None = sys.stderr,
        interval: float = 1.0,
    ) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.stream, self.interval = stream, interval
        self.t0 = time.perf_counter()
        self.last = -float("inf")
        self.errors = 0

    def line(self) -> str:
        """The current progress line."""
        dt = time.perf_counter() - self.t0
        new = self.done - self.start_done
        rate = new / dt if dt > 0 else 0.0
        left = self.total - self.done
        eta = f"ETA {left / rate:.0f} s" if rate > 0 and left else ("done" if not left else "ETA ?")
        pct = 100.0 * self.done / self.total if self.total else 100.0
        err = f", {self.errors} failed" if self.errors else ""
        return (
            f"study: {self.done}/{self.total} tasks ({pct:.0f} %), {rate:.2f} tasks/s, {eta}{err}"
        )

    def update(self, n: int = 1, *, failed: bool = False) -> None:
        """Count ``n`` finished tasks and print when due."""
        self.done += n
        self.errors += int(failed)
        now = time.perf_counter()
        if self.stream is not None and (
            now - self.last >= self.interval or self.done == self.total
        ):
            self.last = now
            print(self.line(), file=self.stream, flush=True)

    def say(self, msg: str) -> None:
        """A message line (not a progress line)."""
        if self.stream is not None:
            print(f"study: {msg}", file=self.stream, flush=True)
