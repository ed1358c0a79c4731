"""A static campaign read back from its folder (``calbench run --resume``).

:func:`load_static_campaign` rebuilds run I's model and the truth from the
files :func:`bench.static.campaign.run_static_campaign` wrote; nothing is
identified again. Re-exported by :mod:`bench.static.records`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calib.io import read_model
from calib.kinematics.model import RobotModel

from .summary import RunFigures, run_figures, significant_changes

__all__ = ["SavedStaticCampaign", "load_static_campaign"]


@dataclass(frozen=True, eq=False)
class SavedStaticCampaign:
    """A static campaign read back from its folder (``calbench run --resume``).

    Nothing is identified again: run I's model is its ``result.json``
    estimates (or the exact values a later job saved, see
    :func:`load_static_campaign`).

    Attributes
    ----------
    folder : Path
    record : dict
        ``summary.json`` as written.
    final_record : dict
        ``run-I/result.json`` as written.
    final_model : RobotModel
        The nominal ``model.toml`` with ``final_record``'s estimates.
    truth : RobotModel
        The cold truth (see :func:`load_static_campaign`).
    """

    folder: Path
    record: dict[str, Any]
    final_record: dict[str, Any]
    final_model: RobotModel
    truth: RobotModel

    def summary(self) -> dict[str, Any]:
        """``summary.json`` as written."""
        return self.record

    def markdown(self) -> str:
        """``summary.md`` as written."""
        return (self.folder / "summary.md").read_text()

    def table_2_2(self) -> str:
        """``table-2.2.txt`` as written."""
        return (self.folder / "table-2.2.txt").read_text()

    def run_figures(self) -> dict[str, RunFigures]:
        """Per run, the figures of :meth:`summary` (:func:`run_figures`)."""
        return run_figures(self.summary())

    def significant_changes(self) -> dict[str, tuple[str, ...]]:
        """Per comparison, the significant parameters (:func:`significant_changes`)."""
        return significant_changes(self.summary())


def _with_values(nominal: RobotModel, values: Mapping[str, float], factor: bool) -> RobotModel:
    f = nominal.unit_factors() if factor else np.ones(len(nominal.parameters))
    v = nominal.vector().copy()
    for p in nominal.parameters:
        v[p.index] = float(values[p.name]) * f[p.index]
    return nominal.with_vector(v)


def load_static_campaign(
    folder: str | Path,
    *,
    truth_si: Mapping[str, float] | None = None,
    final_si: Mapping[str, float] | None = None,
) -> SavedStaticCampaign | None:
    """Read a campaign folder back; None when it holds no complete campaign.

    Parameters
    ----------
    folder : str or Path
        What :func:`bench.static.campaign.run_static_campaign` wrote.
    truth_si : dict of str to float, optional
        The true parameters in SI by name, when a later job saved them
        exactly; otherwise the truth is ``truth.json``'s ``cold_parameters``
        (file units, so to about one unit in the last place).
    final_si : dict of str to float, optional
        Run I's identified parameters in SI by name, likewise; otherwise its
        ``result.json`` estimates (which map back exactly where a number in
        file units can, else to one unit in the last place).

    Returns
    -------
    SavedStaticCampaign or None
    """
    folder = Path(folder)
    run = folder / "run-I"
    needed = [folder / "summary.json", run / "model.toml", run / "result.json", run / "truth.json"]
    if not all(p.exists() for p in needed):
        return None
    nominal = read_model(run / "model.toml")
    result = json.loads((run / "result.json").read_text())
    if final_si is None:
        est = {p["name"]: p["estimate"] for p in result["parameters"]}
        final = _with_values(nominal, est, True)
    else:
        final = _with_values(nominal, final_si, False)
    if truth_si is None:
        cold = json.loads((run / "truth.json").read_text())["cold_parameters"]
        truth = _with_values(nominal, cold, True)
    else:
        truth = _with_values(nominal, truth_si, False)
    return SavedStaticCampaign(
        folder, json.loads((folder / "summary.json").read_text()), result, final, truth
    )
