"""Kinematic-only virtual measurements: perturbed truth, encoders and a noisy CMA.

This is the thesis' numerical simulation (section 2.3.4) with the A4's
instruments: a true parameter set drawn around the nominal one, encoder
readings quantized to whole counts through the true transducer model, and
site positions measured in the world (CMA) frame with Gaussian noise. It
needs no MuJoCo; the MuJoCo-backed lab builds on the same records.

Every random draw comes from a ``np.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.chain import chain_frames
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.units import DEG, INCH

__all__ = ["PerturbationSizes", "measure_sites", "perturb", "readings_for_postures"]


@dataclass(frozen=True)
class PerturbationSizes:
    """Standard deviations of the truth about the nominal model [SI].

    The defaults make a nominal model that is off by a few tenths of an inch
    at the end effector, as the thesis found its A4 (accuracy about
    +/- 0.3 in; its Table 2.2 starts at sigma = 0.29 in):

    - ``base_length`` 0.25 in, ``base_angle`` 0.2 deg: where the robot stands
      in the CMA frame (slot 1);
    - ``length`` 0.03 in: every other a, b, c (machining and assembly);
    - ``alpha`` 0.5 deg, ``tilt`` 0.05 deg: rotations about and across the
      joint axes (beta and gamma tilt them);
    - ``theta0_angle`` 0.5 deg, ``theta0_length`` 0.05 in: encoder zeros;
    - ``k_relative`` 2e-4: transducer slopes (gear ratio and screw lead);
    - ``site`` 0: site coordinates (the thesis assumes a precise CRD).
    """

    base_length: float = 0.25 * INCH
    base_angle: float = 0.2 * DEG
    length: float = 0.03 * INCH
    alpha: float = 0.5 * DEG
    tilt: float = 0.05 * DEG
    theta0_angle: float = 0.5 * DEG
    theta0_length: float = 0.05 * INCH
    k_relative: float = 2e-4
    site: float = 0.0


def perturb(
    model: RobotModel, rng: np.random.Generator, sizes: PerturbationSizes | None = None
) -> RobotModel:
    """A true model drawn around ``model``: every parameter perturbed.

    Parameters
    ----------
    model : RobotModel
        Nominal model.
    rng : numpy.random.Generator
    sizes : PerturbationSizes, optional
    """
    sz = sizes or PerturbationSizes()
    v = model.vector().copy()
    for p in model.parameters:
        if p.kind == "shape":
            if p.component < 3:
                sd = sz.base_length if p.slot == 1 else sz.length
            elif p.slot == 1:
                sd = sz.base_angle
            else:
                sd = sz.alpha if p.component == 3 else sz.tilt
            v[p.index] += sd * rng.standard_normal()
        elif p.kind == "theta0":
            sd = sz.theta0_angle if model.joints[p.slot - 1] == "R" else sz.theta0_length
            v[p.index] += sd * rng.standard_normal()
        elif p.kind == "k":
            v[p.index] *= 1.0 + sz.k_relative * rng.standard_normal()
        elif p.kind == "site":
            v[p.index] += sz.site * rng.standard_normal()
    truth = model.with_vector(v)
    if sz.site:
        # sites not marked for estimation are perturbed too: the truth is physical
        from dataclasses import replace

        sites = tuple(
            s if s.estimate else replace(s, xyz=s.xyz + sz.site * rng.standard_normal(3))
            for s in truth.sites
        )
        truth = replace(truth, sites=sites)
    return truth


def readings_for_postures(truth: RobotModel, theta: np.ndarray) -> np.ndarray:
    """Encoder readings (whole counts) at commanded joint variables.

    The controller servoes each joint to the count nearest the command, so
    the readings are integers and the actual joint variable is the true
    transducer model applied to them (eq. 2.4).

    Parameters
    ----------
    truth : RobotModel
        True transducer parameters (linear).
    theta : array, shape (N, n)
        Commanded joint variables [rad] or [m].
    """
    return np.round(truth.readings_for(theta))


def measure_sites(
    truth: RobotModel,
    readings: np.ndarray,
    rng: np.random.Generator,
    *,
    noise: float,
    sites: tuple[str, ...] | None = None,
    labels: list[str] | None = None,
) -> MeasurementSet:
    """Site positions measured in the world frame with Gaussian noise.

    Parameters
    ----------
    truth : RobotModel
    readings : array, shape (N, n)
    rng : numpy.random.Generator
    noise : float
        Standard deviation per coordinate [m] (the CMA's repeatability).
    sites : tuple of str, optional
        Sites measured at every posture (default: all, in model order).
    labels : list of str, optional
        Posture labels (default ``"1" .. "N"``).
    """
    names = sites or tuple(s.name for s in truth.sites)
    V = np.atleast_2d(readings)
    T = chain_frames(truth, V).T_world_slot
    labels = labels or [str(i + 1) for i in range(len(V))]
    post, site, rows, pos = [], [], [], []
    for q in range(len(V)):
        for name in names:
            s = truth.site(name)
            Tq = T[s.link, q]
            post.append(labels[q])
            site.append(name)
            rows.append(V[q])
            pos.append(Tq[:3, :3] @ s.xyz + Tq[:3, 3])
    pos = np.array(pos) + noise * rng.standard_normal((len(pos), 3))
    return MeasurementSet(tuple(post), tuple(site), np.array(rows), pos)
