"""CPU and wall time of the stages of a long job, reported as each stage ends.

``calbench run`` (:func:`bench.pipeline.run_all`) times each of its stages
with a :class:`StageClock`: the process CPU time (user + system of every
thread, :func:`time.process_time`), the wall time, and the CPU time spent
inside MuJoCo's ``rollout`` (:func:`bench.vibration.shaker_test.rollout_cpu_s`),
the simulation floor of the stage. The clock says one line per stage on the
progress printer (stderr) and its record goes to ``timing.json``, never into
the files that repeat byte for byte for a seed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

__all__ = ["StageClock", "StageTime"]


def _rollout_cpu_s() -> float:
    # imported here: the clock itself must not load MuJoCo
    from bench.vibration.shaker_test import rollout_cpu_s

    return rollout_cpu_s()


@dataclass(frozen=True)
class StageTime:
    """What one stage cost.

    Attributes
    ----------
    name : str
    cpu_s : float
        Process CPU time (user + system, all threads) [s].
    wall_s : float
        Wall time [s].
    rollout_cpu_s : float
        Of ``cpu_s``, the CPU time inside MuJoCo's ``rollout`` [s].
    """

    name: str
    cpu_s: float
    wall_s: float
    rollout_cpu_s: float

    def text(self) -> str:
        """``"<name>: 12.3 s CPU (of which MuJoCo rollout 10.1 s), 14.0 s wall"``."""
        sim = f" (of which MuJoCo rollout {self.rollout_cpu_s:.1f} s)" if self.rollout_cpu_s else ""
        return f"{self.name}: {self.cpu_s:.1f} s CPU{sim}, {self.wall_s:.1f} s wall"

    def to_json(self) -> dict[str, Any]:
        """``name``, ``cpu_s``, ``wall_s``, ``rollout_cpu_s``."""
        return {
            "name": self.name,
            "cpu_s": self.cpu_s,
            "wall_s": self.wall_s,
            "rollout_cpu_s": self.rollout_cpu_s,
        }


@dataclass
class StageClock:
    """Times stages one after the other and reports each as it ends.

    ``begin(name)`` ends the stage before it, so that a job marks where each
    stage starts with one line (``end()`` after the last); ``with
    clock.stage(name):`` times a block.

    Attributes
    ----------
    say : callable
        Called with :meth:`StageTime.text` when a stage ends.
    stages : list of StageTime
        The stages timed so far, in order.
    """

    say: Callable[[str], None] = field(default=lambda msg: None)
    stages: list[StageTime] = field(default_factory=list)
    _start: tuple[float, float] = field(
        init=False, repr=False, default_factory=lambda: (time.process_time(), time.perf_counter())
    )
    _open: tuple[str, float, float, float] | None = field(init=False, repr=False, default=None)

    def begin(self, name: str) -> None:
        """End the open stage (:meth:`end`) and start stage ``name``.

        Parameters
        ----------
        name : str
            Label of the stage (the progress line and ``timing.json``).
        """
        self.end()
        self._open = (name, time.process_time(), time.perf_counter(), _rollout_cpu_s())

    def end(self) -> None:
        """End the open stage, if any: record it and say its :meth:`StageTime.text`."""
        if self._open is None:
            return
        name, c0, w0, r0 = self._open
        self._open = None
        st = StageTime(
            name, time.process_time() - c0, time.perf_counter() - w0, _rollout_cpu_s() - r0
        )
        self.stages.append(st)
        self.say(st.text())

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` block as stage ``name`` (recorded also when it raises).

        Parameters
        ----------
        name : str
            Label of the stage (the progress line and ``timing.json``).
        """
        self.begin(name)
        try:
            yield
        finally:
            self.end()

    @property
    def cpu_s(self) -> float:
        """Process CPU time since the clock was made [s]."""
        return time.process_time() - self._start[0]

    @property
    def wall_s(self) -> float:
        """Wall time since the clock was made [s]."""
        return time.perf_counter() - self._start[1]

    def to_json(self) -> dict[str, Any]:
        """The ``calbench-timing/1`` record: totals and ``stages``.

        Returns
        -------
        dict
            ``format``, ``total_s`` (wall), ``cpu_s``, ``rollout_cpu_s``
            (the stages' sum) and ``stages`` (:meth:`StageTime.to_json`, in order).
        """
        return {
            "format": "calbench-timing/1",
            "total_s": self.wall_s,
            "cpu_s": self.cpu_s,
            "rollout_cpu_s": sum(s.rollout_cpu_s for s in self.stages),
            "stages": [s.to_json() for s in self.stages],
        }
