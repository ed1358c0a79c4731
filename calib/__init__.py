"""calib: static kinematic calibration of serial manipulators (numpy/scipy only).

Implements the static method of Bosnik's thesis (shape/pair kinematics,
transducer model, Marquardt least squares, covariance of the estimates) with
identifiability analysis on top. No MuJoCo import anywhere in this package.
"""

from .errors import CalibInputError
from .identifiability import IdentifiabilityReport, RedundantGroup, analyze
from .identify import CalibrationResult, identify
from .io import read_measurements, read_model, write_json, write_measurements, write_model
from .kinematics import chain_frames, site_positions, slot_poses
from .marquardt import IterationLog, Status, marquardt
from .measurements import MeasurementSet
from .model import Parameter, Quantity, RobotModel, Site
from .residuals import Problem
from .results import holdout_check, position_errors, result_record
from .selection import THESIS_CASES, parse_selection, thesis_case

__all__ = [
    "THESIS_CASES",
    "CalibInputError",
    "CalibrationResult",
    "IdentifiabilityReport",
    "IterationLog",
    "MeasurementSet",
    "Parameter",
    "Problem",
    "Quantity",
    "RedundantGroup",
    "RobotModel",
    "Site",
    "Status",
    "analyze",
    "chain_frames",
    "holdout_check",
    "identify",
    "marquardt",
    "parse_selection",
    "position_errors",
    "read_measurements",
    "read_model",
    "result_record",
    "site_positions",
    "slot_poses",
    "thesis_case",
    "write_json",
    "write_measurements",
    "write_model",
]
