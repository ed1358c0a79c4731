"""The correction phase on the virtual robot (thesis section 2.3.3).

The identified parameters go into the controller: requested poses are turned
into encoder counts with the calibrated inverse kinematics
(:func:`calib.kinematics.inverse.inverse_kinematics`), the simulated robot is driven
there and the CMA measures where it went. Before and after calibration the
same targets are requested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.static.lab import WARM, StaticLab
from calib.kinematics.chain import chain_frames
from calib.kinematics.inverse import inverse_kinematics
from calib.kinematics.model import RobotModel

__all__ = ["CorrectionResult", "correction_experiment"]


@dataclass(frozen=True)
class CorrectionResult:
    """Accuracy on requested targets with the nominal and the calibrated controller.

    Attributes
    ----------
    errors_before, errors_after : array, shape (N,)
        Distance between the requested and the measured site position [m].
    quantization : float
        RMS error [m] that rounding the commands to whole counts causes
        alone (computed with the calibrated model).
    cma_noise : float
        RMS of the CMA's reading noise in 3-D [m].
    """

    errors_before: np.ndarray
    errors_after: np.ndarray
    quantization: float
    cma_noise: float

    @property
    def rms_before(self) -> float:
        return float(np.sqrt(np.mean(self.errors_before**2)))

    @property
    def rms_after(self) -> float:
        return float(np.sqrt(np.mean(self.errors_after**2)))

    @property
    def improvement(self) -> float:
        return self.rms_before / self.rms_after


def _site_and_yaw(model: RobotModel, V: np.ndarray, site: str):
    s = model.site(site)
    T = chain_frames(model, V).T_world_slot[s.link]
    return T[:, :3, :3] @ s.xyz + T[:, :3, 3], T[:, :3, :3]


def correction_experiment(
    lab: StaticLab,
    calibrated: RobotModel,
    targets_theta: np.ndarray,
    rng: np.random.Generator,
    *,
    site: str = "ball1",
    t_meas: float = WARM,
    t_zero: float = WARM,
) -> CorrectionResult:
    """Request targets the robot can reach, with the nominal and the calibrated model.

    Parameters
    ----------
    lab : StaticLab
        ``lab.controller`` is the nominal model ("before").
    calibrated : RobotModel
        The identified model ("after").
    targets_theta : array, shape (N, n)
        True joint variables that define the targets: the requested pose is
        where the true robot's ``site`` is there (position and yaw).
    """
    truth = lab.effective_truth(t_meas=t_meas, t_zero=t_zero)
    V_true = truth.readings_for(targets_theta)
    p_target, R_target = _site_and_yaw(truth, V_true, site)
    p_target = p_target - lab.cma.zero_shift  # requested in the CMA frame
    errors = []
    for model in (lab.controller, calibrated):
        ik = inverse_kinematics(
            model, site, p_target, targets_theta, R_target=R_target, yaw_only=True
        )
        V = np.round(model.readings_for(ik.theta))
        meas = lab.measure_counts(V, rng, t_meas=t_meas, t_zero=t_zero, sites=(site,))
        errors.append(np.linalg.norm(meas.position - p_target, axis=1))
    # what rounding to whole counts costs with the calibrated model
    ik = inverse_kinematics(
        calibrated, site, p_target, targets_theta, R_target=R_target, yaw_only=True
    )
    p_round, _ = _site_and_yaw(calibrated, np.round(calibrated.readings_for(ik.theta)), site)
    quant = float(np.sqrt(np.mean(np.sum((p_round - p_target) ** 2, axis=1))))
    return CorrectionResult(errors[0], errors[1], quant, float(np.sqrt(3) * lab.cma.noise))
