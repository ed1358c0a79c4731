"""The tasks of a study and their seeds.

A task's *coordinates* are the value of every setting (the fixed ones and
its factor levels) and its replicate number. Every random stream of a task
is seeded from the study seed, a stage name and a chosen part of those
coordinates through SHA-256 (:func:`stream_seed`), never from the order in
which tasks are made or run: a task gives the same result serially, on one
worker or on many, and when a study is resumed. Streams that leave out some
coordinates are shared between the tasks that agree on the rest (common
random numbers): the static task draws its true robot from the robot and the
replicate only, so every plan and noise level of a replicate calibrates the
same robot.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.study.spec import StudySpec

__all__ = ["Task", "make_tasks", "stream_seed"]


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def stream_seed(study_seed: int, stage: str, coords: dict[str, Any]) -> int:
    """A 63-bit seed from the study seed, a stage and coordinates (order-independent).

    Parameters
    ----------
    study_seed : int
    stage : str
        Name of the random stream (``"truth"``, ``"plan"``, ``"noise"``, ...).
    coords : dict
        The coordinates the stream depends on (JSON-serializable values).

    Returns
    -------
    int
        In ``[0, 2**63)``.
    """
    items = sorted((k, _plain(v)) for k, v in coords.items())
    text = json.dumps([int(study_seed), stage, items], separators=(",", ":"), allow_nan=False)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


@dataclass(frozen=True)
class Task:
    """One virtual experiment of a study.

    Attributes
    ----------
    task_id : int
        Position in the study's enumeration (the result table's key).
    kind : {"static", "wear"}
    study_seed : int
    replicate : int
        0-based.
    factors : tuple of (str, object)
        The varying settings and this task's levels, in the file's order.
    settings : dict
        Every setting of the kind for this task.
    robots : dict
        The study's declared robots (:class:`bench.study.spec.RobotFile`).
    """

    task_id: int
    kind: str
    study_seed: int
    replicate: int
    factors: tuple[tuple[str, Any], ...]
    settings: dict[str, Any]
    robots: dict

    @property
    def coords(self) -> dict[str, Any]:
        """All coordinates: every setting and the replicate."""
        return {**self.settings, "replicate": self.replicate}

    @property
    def seed(self) -> int:
        """The task's own seed (all coordinates): recorded in the result table."""
        return stream_seed(self.study_seed, "task", self.coords)

    def rng(self, stage: str, keys: Iterable[str] | None = None) -> np.random.Generator:
        """The generator of one stage, from the coordinates ``keys`` (None: all) and the replicate.

        Parameters
        ----------
        stage : str
        keys : iterable of str, optional
            Setting names the stream depends on.

        Returns
        -------
        numpy.random.Generator
        """
        c = self.coords
        sub = c if keys is None else {k: c[k] for k in (*keys, "replicate")}
        return np.random.default_rng(stream_seed(self.study_seed, stage, sub))


def _draw(rng: np.random.Generator, f) -> Any:
    if f.levels:
        return f.levels[int(rng.integers(len(f.levels)))]
    lo, hi = f.low, f.high
    if f.log:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def make_tasks(spec: StudySpec) -> list[Task]:
    """Every task of the study, in enumeration order.

    Grid: the product of the factors' levels in file order, replicates
    innermost. Random: ``samples`` combinations, each level drawn uniformly
    (a range uniformly, or log-uniformly) from the study seed's ``"design"``
    stream, replicates innermost.

    Parameters
    ----------
    spec : StudySpec

    Returns
    -------
    list of Task
    """
    names = spec.factor_names
    if spec.design == "grid":
        combos = list(itertools.product(*(f.levels for f in spec.factors)))
    else:
        rng = np.random.default_rng(stream_seed(spec.seed, "design", {}))
        combos = [tuple(_draw(rng, f) for f in spec.factors) for _ in range(spec.samples)]
    tasks = []
    for combo in combos:
        for r in range(spec.replicates):
            levels = tuple(zip(names, combo, strict=True))
            settings = {**spec.fixed, **dict(levels)}
            tasks.append(Task(len(tasks), spec.kind, spec.seed, r, levels, settings, spec.robots))
    return tasks
