"""calib: calibration of serial manipulators from measurements, numpy/scipy only.

Static calibration after Bosnik's thesis (shape/pair kinematics, transducer
model, Marquardt least squares, covariance of the estimates, identifiability),
FRF estimation, modal identification and the vibrational decomposition. No
MuJoCo import anywhere in this package.

The names below are a lazy facade (PEP 562): ``import calib`` loads no
sub-module; ``calib.identify`` (say) imports :mod:`calib.static.identify` on
first use. Sub-modules: ``calib.kinematics``, ``calib.static``, ``calib.io``,
``calib.frf``, ``calib.modal``, ``calib.vibration``, ``calib.history``,
``calib.units``, ``calib.errors``, ``calib.version``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "BaseSelection": "calib.static.base",
    "BodyMass": "calib.kinematics.static_terms",
    "ComplianceTerm": "calib.kinematics.static_terms",
    "generalized_forces": "calib.kinematics.compliance",
    "CalibInputError": "calib.errors",
    "CalibrationResult": "calib.static.identify",
    "ChainNames": "calib.kinematics.model",
    "FRFEstimate": "calib.frf",
    "IdentifiabilityReport": "calib.static.identifiability",
    "IterationLog": "calib.static.marquardt",
    "MeasurementSet": "calib.static.measurements",
    "ModalModel": "calib.modal",
    "NoiseModel": "calib.static.noise",
    "Parameter": "calib.kinematics.model",
    "Problem": "calib.static.residuals",
    "Quantity": "calib.kinematics.model",
    "RedundantGroup": "calib.static.identifiability",
    "RobotModel": "calib.kinematics.model",
    "Site": "calib.kinematics.model",
    "Status": "calib.static.marquardt",
    "THESIS_CASES": "calib.static.selection",
    "analyze": "calib.static.identifiability",
    "select_base": "calib.static.base",
    "site_jacobian": "calib.kinematics.jacobian",
    "chain_frames": "calib.kinematics.chain",
    "estimate_frf": "calib.frf",
    "estimate_frf_realizations": "calib.frf",
    "extract_modes": "calib.modal",
    "fit_pose": "calib.static.poses",
    "holdout_check": "calib.static.results",
    "identify": "calib.static.identify",
    "inverse_kinematics": "calib.kinematics.inverse",
    "mac": "calib.modal",
    "marquardt": "calib.static.marquardt",
    "parse_selection": "calib.static.selection",
    "points_to_poses": "calib.static.poses",
    "position_errors": "calib.static.results",
    "read_measurements": "calib.io",
    "read_model": "calib.io",
    "read_uff58": "calib.frf",
    "read_dh": "calib.io.dh",
    "read_urdf": "calib.io.urdf",
    "result_record": "calib.static.results",
    "site_positions": "calib.kinematics.chain",
    "slot_poses": "calib.kinematics.chain",
    "thesis_case": "calib.static.selection",
    "write_json": "calib.io",
    "write_measurements": "calib.io",
    "write_model": "calib.io",
    "write_uff58": "calib.frf",
    "write_urdf": "calib.io.urdf",
}

__all__ = [
    "THESIS_CASES",
    "BaseSelection",
    "BodyMass",
    "CalibInputError",
    "CalibrationResult",
    "ChainNames",
    "ComplianceTerm",
    "FRFEstimate",
    "IdentifiabilityReport",
    "IterationLog",
    "MeasurementSet",
    "ModalModel",
    "NoiseModel",
    "Parameter",
    "Problem",
    "Quantity",
    "RedundantGroup",
    "RobotModel",
    "Site",
    "Status",
    "analyze",
    "chain_frames",
    "estimate_frf",
    "estimate_frf_realizations",
    "extract_modes",
    "fit_pose",
    "generalized_forces",
    "holdout_check",
    "identify",
    "inverse_kinematics",
    "mac",
    "marquardt",
    "parse_selection",
    "points_to_poses",
    "position_errors",
    "read_dh",
    "read_measurements",
    "read_model",
    "read_uff58",
    "read_urdf",
    "result_record",
    "select_base",
    "site_jacobian",
    "site_positions",
    "slot_poses",
    "thesis_case",
    "write_json",
    "write_measurements",
    "write_model",
    "write_uff58",
    "write_urdf",
]


def __getattr__(name: str) -> Any:
    """Import the sub-module that defines ``name`` on first access (PEP 562)."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'calib' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # the same names for type checkers and IDEs, never imported at run time
    from calib.errors import CalibInputError
    from calib.frf import (
        FRFEstimate,
        estimate_frf,
        estimate_frf_realizations,
        read_uff58,
        write_uff58,
    )
    from calib.io import read_measurements, read_model, write_json, write_measurements, write_model
    from calib.io.dh import read_dh
    from calib.io.urdf import read_urdf, write_urdf
    from calib.kinematics.chain import chain_frames, site_positions, slot_poses
    from calib.kinematics.compliance import generalized_forces
    from calib.kinematics.inverse import inverse_kinematics
    from calib.kinematics.jacobian import site_jacobian
    from calib.kinematics.model import ChainNames, Parameter, Quantity, RobotModel, Site
    from calib.kinematics.static_terms import BodyMass, ComplianceTerm
    from calib.modal import ModalModel, extract_modes, mac
    from calib.static.base import BaseSelection, select_base
    from calib.static.identifiability import IdentifiabilityReport, RedundantGroup, analyze
    from calib.static.identify import CalibrationResult, identify
    from calib.static.marquardt import IterationLog, Status, marquardt
    from calib.static.measurements import MeasurementSet
    from calib.static.noise import NoiseModel
    from calib.static.poses import fit_pose, points_to_poses
    from calib.static.residuals import Problem
    from calib.static.results import holdout_check, position_errors, result_record
    from calib.static.selection import THESIS_CASES, parse_selection, thesis_case
