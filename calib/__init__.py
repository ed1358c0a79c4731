"""calib: static kinematic calibration of serial manipulators (numpy/scipy only).

Implements the static method of Bosnik's thesis (shape/pair kinematics,
transducer model, Marquardt least squares, covariance of the estimates) with
identifiability analysis on top. No MuJoCo import anywhere in this package.
"""

from calib.errors import CalibInputError
from calib.frf import FRFEstimate, estimate_frf, estimate_frf_realizations, read_uff58, write_uff58
from calib.io.files import (
    read_measurements,
    read_model,
    write_json,
    write_measurements,
    write_model,
)
from calib.kinematics.chain import chain_frames, site_positions, slot_poses
from calib.kinematics.inverse import inverse_kinematics
from calib.kinematics.model import Parameter, Quantity, RobotModel, Site
from calib.modal import ModalModel, extract_modes, mac
from calib.static.identifiability import IdentifiabilityReport, RedundantGroup, analyze
from calib.static.identify import CalibrationResult, identify
from calib.static.marquardt import IterationLog, Status, marquardt
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.static.poses import fit_pose, points_to_poses
from calib.static.residuals import Problem
from calib.static.results import holdout_check, position_errors, result_record
from calib.static.selection import THESIS_CASES, parse_selection, thesis_case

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
