"""calib: static kinematic calibration of serial manipulators (numpy/scipy only).

Implements the static method of Bosnik's thesis (shape/pair kinematics,
transducer model, Marquardt least squares, covariance of the estimates) with
identifiability analysis on top. No MuJoCo import anywhere in this package.
"""

from .errors import CalibInputError
from .identifiability import IdentifiabilityReport, RedundantGroup, analyze
from .identify import CalibrationResult, identify
from .inverse import inverse_kinematics
from .io import read_measurements, read_model, write_json, write_measurements, write_model
from .kinematics import chain_frames, site_positions, slot_poses
from .marquardt import IterationLog, Status, marquardt
from .measurements import MeasurementSet
from .modal import ModalModel, extract_modes, mac
from .model import Parameter, Quantity, RobotModel, Site
from .noise import NoiseModel
from .poses import fit_pose, points_to_poses
from .residuals import Problem
from .results import holdout_check, position_errors, result_record
from .selection import THESIS_CASES, parse_selection, thesis_case
from .spectral import FRFEstimate, estimate_frf, estimate_frf_realizations
from .uff import read_uff58, write_uff58

__all__ = [
    "THESIS_CASES",
    "CalibInputError",
    "CalibrationResult",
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
    "holdout_check",
    "identify",
    "inverse_kinematics",
    "mac",
    "marquardt",
    "parse_selection",
    "points_to_poses",
    "position_errors",
    "read_measurements",
    "read_model",
    "read_uff58",
    "result_record",
    "site_positions",
    "slot_poses",
    "thesis_case",
    "write_json",
    "write_measurements",
    "write_model",
    "write_uff58",
]
