"""The result table of a study: SQLite, one transaction per finished task, resumable.

Why SQLite and not Parquet: the table is written *incrementally* while the
study runs and must survive a kill at any moment. SQLite (Python's standard
library, no new dependency) commits each finished task atomically in WAL
mode, so a killed study loses at most the tasks in flight and ``--resume``
reads exactly which tasks are done; the table can be queried with SQL while
the study runs. Parquet files are immutable: appending means one file (or
row group) per batch and a killed writer leaves a file without its footer,
unreadable; pyarrow would also add a large dependency for a table of a few
thousand rows. For other tools the finished table is exported as CSV
(:meth:`StudyStore.export`), sorted by task, with every float written as its
shortest round-trip decimal, so the same study gives byte-identical files
however it was run.

Tables (file ``study.sqlite``):

- ``meta(key, value)``: ``format``, the spec (JSON) and its digest, the
  number of tasks, the code version of the first run;
- ``runs(run, started, scheduler, workers, code_version, computed, wall_s)``: one row
  per invocation (``computed`` and ``wall_s`` once it finished);
- ``tasks``: ``task_id``, ``replicate``, ``seed``, one column per factor, one
  per metric (:mod:`bench.study.records`), ``error``, ``time_s``, ``run``
  (the invocation that computed it);
- ``estimates(task_id, ordinal, parameter, estimate, expected, truth, std)`` [SI].
"""

from __future__ import annotations

import csv
import io
import json
import math
import sqlite3
from dataclasses import fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bench.study.design import Task
from bench.study.records import (
    EstimateRow,
    StaticMetrics,
    TaskOutcome,
    WearMetrics,
    metric_columns,
)
from bench.study.spec import StudySpec
from calib.errors import CalibInputError
from calib.io import atomic_write_text
from calib.version import code_version

__all__ = ["STORE_FORMAT", "StudyStore"]

STORE_FORMAT = "calbench-study-store/1"

_SQL_TYPES = {int: "INTEGER", float: "REAL", bool: "INTEGER", str: "TEXT"}


def _metric_types(kind: str) -> dict[str, str]:
    cls = StaticMetrics if kind == "static" else WearMetrics
    hints = {"int": "INTEGER", "float": "REAL", "bool": "INTEGER"}
    return {f.name: hints[str(f.type)] for f in fields(cls)}


def _sql_value(v: Any) -> Any:
    if isinstance(v, tuple | list):
        return json.dumps(list(v))
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else repr(v)
    return v


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


class StudyStore:
    """A study's SQLite result table (use :meth:`create` or :meth:`resume`).

    Parameters
    ----------
    conn : sqlite3.Connection
    spec : StudySpec
    """

    def __init__(self, conn: sqlite3.Connection, spec: StudySpec, path: Path) -> None:
        self.conn = conn
        self.spec = spec
        self.path = path
        self.factors = spec.factor_names
        self.metrics = metric_columns(spec.kind)
        self.run = 0

    # -- opening -----------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path, spec: StudySpec, n_tasks: int, *, resume: bool) -> StudyStore:
        """Create the store, or open it to resume the same study.

        Parameters
        ----------
        path : str or Path
            ``study.sqlite``.
        spec : StudySpec
        n_tasks : int
        resume : bool
            Continue an existing store (its spec must be the same); without
            it an existing store is refused.

        Returns
        -------
        StudyStore
        """
        p = Path(path)
        exists = p.exists()
        if exists and not resume:
            raise CalibInputError(
                f"{p}: a study is already stored here (use --resume to continue it)"
            )
        if resume and not exists:
            raise CalibInputError(f"{p}: --resume: no study stored here")
        conn = sqlite3.connect(p, timeout=60.0, isolation_level=None)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        store = cls(conn, spec, p)
        if exists:
            store._check(n_tasks)
        else:
            store._create(n_tasks)
        return store

    def _create(self, n_tasks: int) -> None:
        mtypes = _metric_types(self.spec.kind)
        cols = [
            "task_id INTEGER PRIMARY KEY",
            "replicate INTEGER NOT NULL",
            "seed INTEGER NOT NULL",
        ]
        cols += [f'"{f}"' for f in self.factors]
        cols += [f'"{m}" {mtypes[m]}' for m in self.metrics]
        cols += ["error TEXT NOT NULL", "time_s REAL NOT NULL", "run INTEGER NOT NULL"]
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        c.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        c.execute(
            "CREATE TABLE runs (run INTEGER PRIMARY KEY, started TEXT NOT NULL, "
            "scheduler TEXT NOT NULL, workers INTEGER, code_version TEXT NOT NULL, "
            "computed INTEGER, wall_s REAL)"
        )
        c.execute(f"CREATE TABLE tasks ({', '.join(cols)})")
        c.execute(
            "CREATE TABLE estimates (task_id INTEGER NOT NULL, ordinal INTEGER NOT NULL, "
            "parameter TEXT NOT NULL, estimate REAL, expected REAL, truth REAL, std REAL, "
            "PRIMARY KEY (task_id, ordinal))"
        )
        meta = {
            "format": STORE_FORMAT,
            "spec": json.dumps(self.spec.record(), sort_keys=True),
            "digest": self.spec.digest,
            "n_tasks": str(n_tasks),
            "code_version": code_version(),
        }
        c.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())
        c.execute("COMMIT")

    def _check(self, n_tasks: int) -> None:
        try:
            meta = dict(self.conn.execute("SELECT key, value FROM meta"))
        except sqlite3.DatabaseError as e:
            raise CalibInputError(f"{self.path}: not a study store ({e})") from None
        if meta.get("format") != STORE_FORMAT:
            raise CalibInputError(f"{self.path}: not a study store (format {meta.get('format')!r})")
        if meta.get("digest") != self.spec.digest:
            raise CalibInputError(
                f"{self.path}: --resume: the stored study differs from {self.spec.source} "
                f"(another spec); use a new --out folder"
            )
        if meta.get("n_tasks") != str(n_tasks):
            raise CalibInputError(f"{self.path}: --resume: stored task count differs")

    # -- writing -----------------------------------------------------------------------
    def start_run(self, scheduler: str, workers: int | None) -> int:
        """Record an invocation; its number marks the tasks it computes."""
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        cur = c.execute(
            "INSERT INTO runs (started, scheduler, workers, code_version) VALUES (?, ?, ?, ?)",
            (datetime.now(UTC).isoformat(timespec="seconds"), scheduler, workers, code_version()),
        )
        c.execute("COMMIT")
        self.run = int(cur.lastrowid or 0)
        return self.run

    def finish_run(self, computed: int, wall_s: float) -> None:
        """Record how many tasks this invocation computed and its wall time [s]."""
        self.conn.execute(
            "UPDATE runs SET computed = ?, wall_s = ? WHERE run = ?", (computed, wall_s, self.run)
        )

    def runs(self) -> list[dict[str, Any]]:
        """Every invocation: run, started, scheduler, workers, code_version, computed, wall_s."""
        cur = self.conn.execute("SELECT * FROM runs ORDER BY run")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, row, strict=True)) for row in cur]

    def done(self) -> set[int]:
        """Ids of the tasks already in the table."""
        return {r[0] for r in self.conn.execute("SELECT task_id FROM tasks")}

    def add(self, task: Task, outcome: TaskOutcome) -> None:
        """Write one finished task and its estimates in one transaction."""
        levels = dict(task.factors)
        values = [task.task_id, task.replicate, task.seed]
        values += [_sql_value(levels[f]) for f in self.factors]
        mv = outcome.metric_values(self.spec.kind)
        values += [_sql_value(mv[m]) for m in self.metrics]
        values += [outcome.error, float(outcome.time_s), self.run]
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        c.execute(f"INSERT INTO tasks VALUES ({', '.join('?' * len(values))})", values)
        c.executemany(
            "INSERT INTO estimates VALUES (?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    task.task_id,
                    i,
                    e.parameter,
                    *(_sql_value(v) for v in (e.estimate, e.expected, e.truth, e.std)),
                )
                for i, e in enumerate(outcome.estimates)
            ],
        )
        c.execute("COMMIT")

    # -- reading -----------------------------------------------------------------------
    def outcomes(self) -> dict[int, TaskOutcome]:
        """Every stored task as a :class:`TaskOutcome`, by task id."""
        cls = StaticMetrics if self.spec.kind == "static" else WearMetrics
        ftypes = {f.name: str(f.type) for f in fields(cls)}

        def conv(name: str, v: Any) -> Any:
            t = ftypes[name]
            if t == "float":
                return float("nan") if v is None else float(v)
            return bool(v) if t == "bool" else int(v)

        est: dict[int, list[EstimateRow]] = {}
        for tid, _o, name, *vals in self.conn.execute(
            "SELECT * FROM estimates ORDER BY task_id, ordinal"
        ):
            nums = [float("nan") if v is None else float(v) for v in vals]
            est.setdefault(tid, []).append(EstimateRow(name, *nums))
        cols = ", ".join(f'"{m}"' for m in self.metrics)
        out = {}
        for tid, error, t, *mv in self.conn.execute(
            f"SELECT task_id, error, time_s, {cols} FROM tasks ORDER BY task_id"
        ):
            metrics = (
                None if error else cls(*(conv(n, v) for n, v in zip(self.metrics, mv, strict=True)))
            )
            out[tid] = TaskOutcome(tid, metrics, tuple(est.get(tid, ())), float(t), error)
        return out

    def export(self, folder: str | Path) -> tuple[Path, Path, Path]:
        """Write ``results.csv``, ``estimates.csv`` and ``timing.csv`` (atomically), sorted by task.

        ``results.csv`` and ``estimates.csv`` hold only what the task computed
        (identical however the study ran); ``timing.csv`` the run times and
        which invocation computed each task.

        Returns
        -------
        tuple of Path
        """
        folder = Path(folder)
        qcols = ["task_id", "replicate", "seed", *self.factors, *self.metrics, "error"]
        sel = ", ".join(f'"{c}"' for c in qcols)
        paths = []
        for name, header, query in (
            ("results.csv", qcols, f"SELECT {sel} FROM tasks ORDER BY task_id"),
            (
                "estimates.csv",
                ["task_id", "parameter", "estimate", "expected", "truth", "std"],
                "SELECT task_id, parameter, estimate, expected, truth, std FROM estimates "
                "ORDER BY task_id, ordinal",
            ),
            (
                "timing.csv",
                ["task_id", "time_s", "run"],
                "SELECT task_id, time_s, run FROM tasks ORDER BY task_id",
            ),
        ):
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(header)
            for row in self.conn.execute(query):
                w.writerow([_csv_value(v) for v in row])
            path = folder / name
            atomic_write_text(path, buf.getvalue())
            paths.append(path)
        return paths[0], paths[1], paths[2]

    def close(self) -> None:
        """Close the connection (the WAL is checkpointed into the file)."""
        self.conn.close()
