"""Trend plots of a robot's static parameters, with error bars and flagged sessions.

matplotlib is imported inside :func:`plot_trends` only (``import calib.history``
does not load it) and used through its object API (:class:`matplotlib.figure.Figure`,
no pyplot, no backend switch); the image is written through
:func:`calib.io.atomic_output`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

from .changes import ChangeFlag
from .records import RobotInfo
from .store import HistoryStore

__all__ = ["plot_trends"]


def plot_trends(
    store: HistoryStore,
    robot: str | RobotModel | RobotInfo,
    names: Sequence[str],
    path: str | os.PathLike[str],
    *,
    flags: Sequence[ChangeFlag] = (),
) -> Path:
    """Plot parameter estimates over time with error bars of +/- 2 std.

    Parameters
    ----------
    store : HistoryStore
        The store to read.
    robot : str, RobotModel or RobotInfo
        The robot (looked up by name).
    names : sequence of str
        Static parameters, one panel each (value [the parameter's unit] against
        the time the data were taken, UTC).
    path : str or path-like
        Image file (format from the suffix, e.g. ``.png``), written atomically:
        nothing partial is ever left at ``path``.
    flags : sequence of ChangeFlag, optional
        Static flags to mark (red rings).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    CalibInputError
        No names, an unknown robot or parameter.
    """
    from matplotlib.figure import Figure

    from calib.io import atomic_output

    names = list(names)
    if not names:
        raise CalibInputError("names: expected at least one parameter")
    info = store.robot(robot)
    path = Path(path)
    fig = Figure(figsize=(7.0, 2.2 * len(names) + 0.6), layout="constrained")
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, names, strict=True):
        t, v, s = store.parameter_history(info.name, name)
        has = np.isfinite(s)
        ax.errorbar(t[has], v[has], yerr=2 * s[has], fmt="o", capsize=3, label="estimate +/- 2 std")
        if np.any(~has):
            ax.plot(t[~has], v[~has], "x", color="gray", label="no std (fixed)")
        at = {
            np.datetime64(f.taken_at.replace(tzinfo=None), "us")
            for f in flags
            if f.kind == "static" and f.parameter == name
        }
        hit = np.isin(t, list(at))
        if np.any(hit):
            ax.plot(t[hit], v[hit], "o", ms=12, mfc="none", mec="red", label="flagged")
        unit = info.parameter_units[info.parameter_names.index(name)]
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[0].set_title(f"{info.name}: parameter history")
    axes[-1].set_xlabel("taken at (UTC)")
    # the format from the suffix of ``path``, not of the temporary name (``.tmp.png``);
    # without a suffix, matplotlib's default format
    with atomic_output(path) as tmp, open(tmp, "wb") as fh:
        fig.savefig(fh, dpi=110, format=path.suffix[1:] or None)
    return path
