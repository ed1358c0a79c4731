"""The answers of a study as figures (matplotlib through :mod:`bench.report.figures`).

Each figure is drawn when the study varies what it needs:

- ``heldout-vs-postures.png`` (factor ``n_postures``): held-out RMS after
  calibration against the number of postures, one line per plan (median and
  5-95 % band over the other factors' tasks at that point), the noise floor
  predicted from the covariance dashed; one panel per noise level;
- ``error-vs-noise.png`` (factor ``noise_um``): the same against the CMA
  noise, one panel per number of postures;
- ``covariance-calibration.png`` (static studies with replicates): observed
  spread of the estimates over replicates against their predicted standard
  errors (:mod:`bench.study.covariance`);
- ``wear.png`` (wear studies with factor ``stiffness_loss``): detection delay
  and false-alarm rate against the stiffness loss per month.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bench.report.figures import new_figure, save_figure
from bench.study.covariance import ASSESS_DOF, covariance_calibration
from bench.study.design import Task
from bench.study.records import TaskOutcome
from bench.study.spec import StudySpec
from bench.study.summary import metric_values

__all__ = [
    "plot_covariance_calibration",
    "plot_heldout",
    "plot_wear",
    "study_figures",
]

UM = 1e-6


def _plain_log_axis(axis) -> None:
    """Ticks at 1, 2, 5 per decade labelled as plain numbers (a log axis of um)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _level(t: Task, name: str, default):
    return dict(t.factors).get(name, default)


def _panel_levels(levels: list, k: int = 4) -> list:
    if len(levels) <= k:
        return levels
    return [levels[i] for i in np.round(np.linspace(0, len(levels) - 1, k)).astype(int)]


def plot_heldout(
    spec: StudySpec,
    tasks: Sequence[Task],
    outcomes: dict[int, TaskOutcome],
    path: Path,
    *,
    x: str,
    panel: str,
) -> Path:
    """Held-out RMS after calibration [um] against ``x``: lines per plan, panels per ``panel``.

    Parameters
    ----------
    spec : StudySpec
    tasks, outcomes
        The study's tasks and their outcomes.
    path : Path
    x : str
        ``"n_postures"`` or ``"noise_um"``.
    panel : str
        The factor that gets one panel per level (if it varies).
    """
    ok = [t for t in tasks if t.task_id in outcomes and outcomes[t.task_id].metrics is not None]
    panels = sorted({_level(t, panel, spec.fixed[panel]) for t in ok})
    panels = _panel_levels(panels)
    plans = sorted({_level(t, "plan", spec.fixed["plan"]) for t in ok})
    fig = new_figure((4.2 * len(panels), 3.8))
    fig.set_layout_engine("constrained")
    axes = fig.subplots(1, len(panels), squeeze=False, sharey=True)[0]
    colors = dict(zip(plans, ("C0", "C1", "C2", "C3", "C4"), strict=False))
    for ax, pv in zip(axes, panels, strict=True):
        for plan in plans:
            sel = [
                t
                for t in ok
                if _level(t, panel, spec.fixed[panel]) == pv
                and _level(t, "plan", spec.fixed["plan"]) == plan
            ]
            xs = sorted({_level(t, x, spec.fixed[x]) for t in sel})
            med, lo, hi, floor = [], [], [], []
            for xv in xs:
                o = [outcomes[t.task_id] for t in sel if _level(t, x, spec.fixed[x]) == xv]
                v = np.array([metric_values(oo, "holdout_rms_after") for oo in o]) / UM
                f = np.array([metric_values(oo, "noise_floor") for oo in o]) / UM
                v, f = v[np.isfinite(v)], f[np.isfinite(f)]
                p5, p50, p95 = np.percentile(v, [5, 50, 95]) if len(v) else (np.nan,) * 3
                med.append(p50)
                lo.append(p5)
                hi.append(p95)
                floor.append(np.median(f) if len(f) else np.nan)
            c = colors.get(plan, "k")
            ax.plot(xs, med, "o-", color=c, label=f"{plan} (median, 5-95 %)")
            ax.fill_between(xs, lo, hi, color=c, alpha=0.15, linewidth=0)
            ax.plot(xs, floor, "--", color=c, linewidth=1, label=f"{plan} noise floor")
        ax.set_yscale("log")
        _plain_log_axis(ax.yaxis)
        ax.set_xlabel("calibration postures" if x == "n_postures" else "CMA noise per axis [um]")
        if x == "noise_um":
            ax.set_xscale("log")
            _plain_log_axis(ax.xaxis)
            ax.set_xticks(sorted({_level(t, x, spec.fixed[x]) for t in ok}))
        unit = " um" if panel == "noise_um" else ""
        ax.set_title(
            f"{panel} = {pv:g}{unit}" if isinstance(pv, int | float) else f"{panel} = {pv}"
        )
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("held-out RMS after calibration [um]")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{spec.name}: held-out error, {len(ok)} tasks")
    return save_figure(fig, path)


def plot_covariance_calibration(
    tasks: Sequence[Task], outcomes: dict[int, TaskOutcome], path: Path
) -> Path:
    """Observed spread of the estimates over replicates against the predicted standard errors."""
    cc = covariance_calibration(tasks, outcomes)
    fig = new_figure((10.0, 4.2))
    fig.set_layout_engine("constrained")
    a, b = fig.subplots(1, 2)
    if cc.cells:
        pred = np.array([c.predicted for c in cc.cells])
        obs = np.array([c.observed for c in cc.cells])
        a.loglog(pred, obs, ".", markersize=3, alpha=0.5)
        lim = np.array([min(pred.min(), obs.min()), max(pred.max(), obs.max())])
        a.plot(lim, lim, "k-", linewidth=1, label="observed = predicted")
        a.plot(lim, 1.2 * lim, "k:", linewidth=1, label="+/- 20 %")
        a.plot(lim, lim / 1.2, "k:", linewidth=1)
        a.legend(fontsize=7)
    a.set_xlabel("predicted standard error (RMS over replicates) [SI]")
    a.set_ylabel("observed spread over replicates [SI]")
    a.set_title("each parameter in each cell")
    k = np.arange(len(cc.parameters))
    b.axhspan(0.8, 1.2, color="0.9", label="predicted within 20 %")
    for mask, style, lab in (
        (cc.assessed, "o", f"observed / predicted, dof >= {ASSESS_DOF} (95 % sampling band)"),
        (~cc.assessed, "x", f"dof < {ASSESS_DOF} (not assessed)"),
    ):
        if mask.any():
            b.errorbar(
                k[mask],
                cc.ratio[mask],
                yerr=np.abs(cc.band[mask].T - 1.0) * cc.ratio[mask],
                fmt=style,
                markersize=4,
                capsize=2,
                label=lab,
            )
    b.axhline(1.0, color="k", linewidth=1)
    b.set_xticks(k)
    b.set_xticklabels(cc.parameters, rotation=90, fontsize=7)
    b.set_ylabel("observed spread / predicted standard error")
    ok = cc.assessed
    worst = f"worst {100 * cc.worst():.0f} %" if ok.any() else "none assessed"
    b.set_title(f"pooled over cells: {int(ok.sum())} parameters with dof >= {ASSESS_DOF}, {worst}")
    b.legend(fontsize=7, loc="upper right")
    return save_figure(fig, path)


def plot_wear(
    spec: StudySpec, tasks: Sequence[Task], outcomes: dict[int, TaskOutcome], path: Path
) -> Path:
    """Detection delay and false-alarm rate against the radial stiffness loss per month."""
    ok = [t for t in tasks if t.task_id in outcomes and outcomes[t.task_id].metrics is not None]
    losses = sorted({_level(t, "stiffness_loss", spec.fixed["stiffness_loss"]) for t in ok})
    fig = new_figure((9.0, 3.8))
    fig.set_layout_engine("constrained")
    a, b = fig.subplots(1, 2)
    med, lo, hi, rate, fa, fa_lo, fa_hi = [], [], [], [], [], [], []
    for s in losses:
        ms = [outcomes[t.task_id].metrics for t in ok if _level(t, "stiffness_loss", None) == s]
        d = np.array([m.detection_delay for m in ms if m.detected], float)  # type: ignore[union-attr]
        p5, p50, p95 = np.percentile(d, [5, 50, 95]) if len(d) else (np.nan,) * 3
        med.append(p50)
        lo.append(p5)
        hi.append(p95)
        rate.append(np.mean([m.detected for m in ms]))  # type: ignore[union-attr]
        n = sum(m.healthy_tested for m in ms)  # type: ignore[union-attr]
        k = sum(m.false_alarms for m in ms)  # type: ignore[union-attr]
        # Wilson 95 % interval of a binomial rate
        p = k / n if n else np.nan
        z = 1.96
        c = (p + z * z / (2 * n)) / (1 + z * z / n) if n else np.nan
        h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n) if n else np.nan
        fa.append(p)
        fa_lo.append(c - h)
        fa_hi.append(c + h)
    x = 100 * np.array(losses)
    a.plot(x, med, "o-", label="median delay (detected scenarios)")
    a.fill_between(x, lo, hi, alpha=0.2, linewidth=0, label="5-95 %")
    for xi, yi, r in zip(x, med, rate, strict=True):
        a.annotate(f"{100 * r:.0f} % detected", (xi, 0 if np.isnan(yi) else yi), fontsize=7)
    a.set_xlabel("radial bearing stiffness loss per month [%]")
    a.set_ylabel("detection delay after onset [months]")
    a.legend(fontsize=7)
    b.errorbar(x, fa, yerr=[np.array(fa) - fa_lo, np.array(fa_hi) - fa], fmt="o", capsize=3)
    b.set_xlabel("radial bearing stiffness loss per month [%]")
    b.set_ylabel("false-alarm rate per healthy month")
    b.set_ylim(bottom=0)
    fig.suptitle(f"{spec.name}: {len(ok)} wear scenarios")
    return save_figure(fig, path)


def study_figures(
    spec: StudySpec, tasks: Sequence[Task], outcomes: dict[int, TaskOutcome], folder: Path
) -> list[Path]:
    """Draw every figure the study's factors allow into ``folder``; returns their paths."""
    names = spec.factor_names
    out = []
    if spec.kind == "wear":
        if "stiffness_loss" in names:
            out.append(plot_wear(spec, tasks, outcomes, folder / "wear.png"))
        return out
    if not any(o.metrics is not None for o in outcomes.values()):
        return out
    if "n_postures" in names:
        out.append(
            plot_heldout(
                spec,
                tasks,
                outcomes,
                folder / "heldout-vs-postures.png",
                x="n_postures",
                panel="noise_um",
            )
        )
    if "noise_um" in names:
        out.append(
            plot_heldout(
                spec,
                tasks,
                outcomes,
                folder / "error-vs-noise.png",
                x="noise_um",
                panel="n_postures",
            )
        )
    if spec.replicates >= 2:
        out.append(
            plot_covariance_calibration(tasks, outcomes, folder / "covariance-calibration.png")
        )
    return out
