"""Summary per factor level: median and the 5-95 % band of each metric.

For every factor and each of its levels (and for the whole study, factor
``*``), over the tasks at that level that succeeded: count, mean, median,
5th and 95th percentile of each summarized metric. Written as
``summary.csv`` (SI, lengths in m) and ``summary.md`` (lengths in um).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.study.design import Task
from bench.study.records import TaskOutcome
from bench.study.spec import StudySpec
from calib.io import atomic_write_text

__all__ = ["METRICS", "LevelSummary", "metric_values", "summarize", "write_summary"]

#: summarized metrics per kind: (name, unit)
METRICS = {
    "static": (
        ("holdout_rms_after", "m"),
        ("holdout_rms_before", "m"),
        ("noise_floor", "m"),
        ("holdout_max_after", "m"),
        ("iterations", "1"),
    ),
    "wear": (
        ("detected", "1"),
        ("detection_delay", "month"),
        ("false_alarm_rate", "1"),
    ),
}


@dataclass(frozen=True)
class LevelSummary:
    """One metric over the tasks at one factor level.

    Attributes
    ----------
    factor : str
        ``"*"`` for the whole study.
    level : str
    metric, unit : str
    n : int
        Tasks with a value.
    mean, median, p5, p95 : float
        NaN when ``n == 0``.
    """

    factor: str
    level: str
    metric: str
    unit: str
    n: int
    mean: float
    median: float
    p5: float
    p95: float


def metric_values(outcome: TaskOutcome, metric: str) -> float:
    """The value of a summarized metric for one task (NaN when it has none).

    ``detection_delay`` is NaN for a scenario never detected (its rate is
    ``detected``); ``false_alarm_rate`` is ``false_alarms / healthy_tested``.
    """
    m = outcome.metrics
    if m is None:
        return float("nan")
    if metric == "false_alarm_rate":
        ht = m.healthy_tested  # type: ignore[union-attr]
        return m.false_alarms / ht if ht else float("nan")  # type: ignore[union-attr]
    if metric == "detection_delay" and not m.detected:  # type: ignore[union-attr]
        return float("nan")
    return float(getattr(m, metric))


def _level_text(v) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def summarize(
    spec: StudySpec, tasks: Sequence[Task], outcomes: dict[int, TaskOutcome]
) -> list[LevelSummary]:
    """Summaries of every metric per factor level and for the whole study.

    Parameters
    ----------
    spec : StudySpec
    tasks : sequence of Task
    outcomes : dict of int to TaskOutcome
        Tasks missing here are left out.

    Returns
    -------
    list of LevelSummary
    """
    groups: list[tuple[str, str, list[Task]]] = [("*", "all", list(tasks))]
    for f in spec.factor_names:
        levels: dict[str, list[Task]] = {}
        for t in tasks:
            levels.setdefault(_level_text(dict(t.factors)[f]), []).append(t)
        groups += [(f, lv, ts) for lv, ts in levels.items()]
    out = []
    for factor, level, ts in groups:
        for metric, unit in METRICS[spec.kind]:
            v = np.array(
                [metric_values(outcomes[t.task_id], metric) for t in ts if t.task_id in outcomes]
            )
            v = v[np.isfinite(v)]
            if len(v):
                mean, med, p5, p95 = (
                    float(np.mean(v)),
                    *(float(x) for x in np.percentile(v, [50, 5, 95])),
                )
            else:
                mean = med = p5 = p95 = float("nan")
            out.append(LevelSummary(factor, level, metric, unit, len(v), mean, med, p5, p95))
    return out


def _md_value(v: float, unit: str) -> str:
    if not np.isfinite(v):
        return "-"
    if unit == "m":
        return f"{v * 1e6:.3g}"
    return f"{v:.3g}"


def write_summary(
    spec: StudySpec, tasks: Sequence[Task], outcomes: dict[int, TaskOutcome], folder: Path
) -> list[Path]:
    """Write ``summary.csv`` and ``summary.md`` into ``folder``; returns their paths."""
    rows = summarize(spec, tasks, outcomes)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["factor", "level", "metric", "unit", "n", "mean", "median", "p5", "p95"])
    for r in rows:
        w.writerow(
            [
                r.factor,
                r.level,
                r.metric,
                r.unit,
                r.n,
                *(repr(x) for x in (r.mean, r.median, r.p5, r.p95)),
            ]
        )
    atomic_write_text(folder / "summary.csv", buf.getvalue())
    lines = [
        f"# Study {spec.name}: {len(outcomes)} of {len(tasks)} tasks",
        "",
        "Median and 5-95 % band per factor level (lengths in um).",
        "",
        "| factor | level | metric | n | median | 5 % | 95 % |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        unit = "um" if r.unit == "m" else r.unit
        lines.append(
            f"| {r.factor} | {r.level} | {r.metric} [{unit}] | {r.n} "
            f"| {_md_value(r.median, r.unit)} "
            f"| {_md_value(r.p5, r.unit)} | {_md_value(r.p95, r.unit)} |"
        )
    atomic_write_text(folder / "summary.md", "\n".join(lines) + "\n")
    return [folder / "summary.csv", folder / "summary.md"]
