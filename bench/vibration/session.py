"""One vibrational calibration session: shaker tests at postures, decomposition, spectra.

The loop of thesis section 3.3.4: at each vibration posture the rig is built
on the robot, the shaker test is run (or its saved FRF file read back), the
end-effector accelerometer's inertance FRFs, measured in the site's frame,
are turned into receptances in the **world** frame (the frame of the static
Jacobian), and the postures are stacked and decomposed into the spectra of
the selected parameters (:func:`calib.vibration.decompose.decompose`, eqs.
3.2-3.3). ``calbench run`` (:mod:`bench.pipeline`) and the wear scenario
(:mod:`bench.vibration.wear`) both run it through :func:`vibration_session`.

Units come from the model: the spectrum of a parameter of quantity
:class:`calib.kinematics.model.Quantity` ``LENGTH`` is in m/N, ``ANGLE`` in
rad/N, slopes per reading unit per N. Lines where a spectrum has no finite
standard error (a parameter not identifiable there, no degrees of freedom)
are left out of what is recorded, never given a made-up one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.robot.a4 import a4_posture_plan
from bench.vibration.calibration import (
    parameter_truth,
    posture_jacobians,
    site_rotation,
    world_receptance,
)
from bench.vibration.campaign import save_frf
from bench.vibration.rig import EE_ACCELEROMETER, build_rig
from bench.vibration.shaker_test import Excitation, ShakerRecording, linear_model, run_test
from calib.frf.covariance import FRFNoiseCovariance, frf_noise_covariance
from calib.kinematics.model import Quantity, RobotModel

__all__ = [
    "PostureRecord",
    "frf_path",
    "measure_posture",
    "spectrum_unit",
    "vibration_session",
]

#: SI unit of a parameter vibration per newton, by the parameter's quantity
_SI_PER_N = {
    Quantity.LENGTH: "m/N",
    Quantity.ANGLE: "rad/N",
    Quantity.SLOPE_LENGTH: "m/reading/N",
    Quantity.SLOPE_ANGLE: "rad/reading/N",
}


def spectrum_unit(model: RobotModel, name: str) -> str:
    """SI unit of the vibration spectrum of parameter ``name`` per newton.

    Parameters
    ----------
    model : RobotModel
    name : str
        Parameter name.

    Returns
    -------
    str
        ``"m/N"``, ``"rad/N"``, ``"m/reading/N"`` or ``"rad/reading/N"``, from
        ``model.parameter(name).quantity``.
    """
    return _SI_PER_N[model.parameter(name).quantity]


@dataclass(frozen=True, eq=False)
class PostureRecord:
    """The shaker test at one vibration posture, as the decomposition uses it.

    Attributes
    ----------
    posture : int
        Static plan posture number (1-based).
    freq_hz : array, shape (n_lines,)
        Excited lines [Hz].
    outputs : tuple of str
        ``"<site>.<x|y|z>"`` per row, axes of the site's frame.
    inertance : complex array, shape (n_outputs, n_lines)
        Measured inertance [(m/s^2)/N] in the site's frame.
    coherence : array, shape (n_outputs, n_lines)
    exact : complex array, shape (n_outputs, n_lines)
        Exact inertance of the linearized model [(m/s^2)/N], site frame.
    n_averages : int
        Averages behind the FRF estimate.
    skip_periods : int
        Transient periods skipped.
    receptance : complex array, shape (3, n_lines) or None
        End-effector receptance in the world frame [m/N]: the decomposition's input.
    jacobian : array, shape (3, len(names)) or None
        Static Jacobian of the end-effector position at the posture [m per SI unit],
        where the static model's compliance puts the robot under gravity
        (:func:`bench.vibration.calibration.posture_jacobians`).
    truth : complex array, shape (len(names), n_lines) or None
        True parameter vibrations per newton [SI unit / N].
    names : tuple of str
        Parameter columns of ``jacobian`` and rows of ``truth``.
    noise : FRFNoiseCovariance or None
        Complex covariance of the inertance's errors between the outputs, from
        the periods and the realizations of the test (None when the file holds
        no time series).
    rotation : array, shape (3, 3) or None
        Accelerometer site frame to world frame at the test's equilibrium.
    tilt : array, shape (3, len(names)) or None
        The gravity-tilt term of the accelerometer
        (:func:`calib.vibration.loaded.gravity_tilt`) [m/s^2 per SI unit]: the
        receptance's Jacobian at ``w`` is ``jacobian + tilt / w^2``.
    structure : array, shape (3, len(names)) or None
        The static model's rigid Jacobian at the posture (no sag): what decides
        identifiability (docs/decomposition.md).
    gravity : array, shape (3,) or None
        Gravitational acceleration of the test, world frame [m/s^2] (declared:
        the rig's).
    static_jacobian, static_tilt : array, shape (3, len(names), k) or None
        Derivatives of ``jacobian`` and ``tilt`` by the static model's ``k``
        uncertain parameters (errors in variables,
        :func:`bench.vibration.static_prior.with_static_uncertainty`).
    """

    posture: int
    freq_hz: np.ndarray
    outputs: tuple[str, ...]
    inertance: np.ndarray
    coherence: np.ndarray
    exact: np.ndarray
    n_averages: int
    skip_periods: int
    receptance: np.ndarray | None = None
    jacobian: np.ndarray | None = None
    truth: np.ndarray | None = None
    names: tuple[str, ...] = ()
    noise: FRFNoiseCovariance | None = None
    rotation: np.ndarray | None = None
    tilt: np.ndarray | None = None
    structure: np.ndarray | None = None
    gravity: np.ndarray | None = None
    static_jacobian: np.ndarray | None = None
    static_tilt: np.ndarray | None = None

    @classmethod
    def from_test(cls, posture: int, test: ShakerRecording) -> PostureRecord:
        """The site-frame part of a record from a test (no world data, Jacobian or truth)."""
        lines = test.lines
        return cls(
            int(posture),
            test.frf.freq_hz[lines],
            tuple(test.accel_names),
            test.frf.H[:, lines],
            test.frf.coherence[:, lines],
            test.exact,
            int(test.frf.n_averages),
            int(test.skip_periods),
            noise=frf_noise_covariance(
                test.force,
                test.accel,
                period=test.period,
                skip_periods=test.skip_periods,
                lines=lines,
            ),
        )

    @classmethod
    def from_file(cls, posture: int, path: str | Path) -> PostureRecord:
        """The site-frame part of a record from a saved FRF file (:func:`save_frf`)."""
        z = np.load(path)
        lines = z["lines"]
        noise = None
        if "force" in z and "accel" in z:
            noise = frf_noise_covariance(
                z["force"],
                z["accel"],
                period=int(z["period"]),
                skip_periods=int(z["skip_periods"]),
                lines=lines,
            )
        return cls(
            int(posture),
            z["freq_hz"][lines],
            tuple(str(s) for s in z["outputs"]),
            z["H"][:, lines],
            z["coherence"][:, lines],
            z["exact"],
            int(z["n_averages"]),
            int(z["skip_periods"]),
            noise=noise,
        )

    def rows(self, site: str = "ee") -> list[int]:
        """Rows of the ``x, y, z`` outputs of accelerometer ``site``."""
        return [self.outputs.index(f"{site}.{c}") for c in "xyz"]

    @property
    def weights(self) -> np.ndarray:
        """Decomposition weights of the world receptance rows: ee coherence in [0, 1], (3, n_lines).

        Each world row mixes the three site-frame rows; the weight of row ``i``
        is the coherence of site row ``i`` (the thesis weights by coherence).
        """
        return np.clip(self.coherence[self.rows()], 0, 1)

    def random_error(self) -> np.ndarray:
        """Bendat-Piersol normalized random error of ``|H|``, shape (n_outputs, n_lines).

        ``sqrt((1 - gamma^2) / (2 gamma^2 n_averages))`` as
        :meth:`calib.frf.estimate.FRFEstimate.random_error`.
        """
        g2 = np.clip(self.coherence, 0.0, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (1.0 - g2) / (2.0 * g2 * self.n_averages)
        ratio[(g2 == 0) & np.isfinite(self.coherence)] = np.inf
        return np.sqrt(ratio)

    def world_noise(self, total: bool = True) -> tuple[np.ndarray, int]:
        """Noise covariance of :attr:`receptance` (world x, y, z), shape (3, 3, n_lines) [(m/N)^2].

        ``R C R^T / w^4`` with ``C`` the site-frame inertance covariance of the
        accelerometer's rows and ``R`` :attr:`rotation`.

        Parameters
        ----------
        total : bool
            The scatter over realizations (noise and nonlinear distortion,
            ``M - 1`` degrees of freedom) or, False, over periods (noise only,
            ``M (P - 1)``).

        Returns
        -------
        cov : complex array, shape (3, 3, n_lines)
        dof : int
            Complex degrees of freedom of the estimate.
        """
        if self.noise is None or self.rotation is None:
            raise ValueError(f"posture {self.posture}: no noise covariance (no time series)")
        rows = self.rows()
        c = (self.noise.cov_total if total else self.noise.cov)[np.ix_(rows, rows)]
        R = self.rotation
        w4 = (2 * np.pi * self.freq_hz) ** 4
        cov = np.einsum("ij,jkf,lk->ilf", R, c, R) / w4
        return cov, self.noise.dof_total if total else self.noise.dof

    @property
    def coherence_share(self) -> float:
        """Share of the output lines with coherence above 0.9."""
        return float((self.coherence > 0.9).mean())

    @property
    def magnitude_error_over_bound_rms(self) -> float:
        """RMS over the coherent lines of ``| |H| - |H_exact| | / |H_exact|`` over its bound.

        The bound is :meth:`random_error`, one standard deviation of the
        relative magnitude error: ~1 for an honest FRF estimate.
        """
        ok = self.coherence > 0.9
        rel = np.abs(np.abs(self.inertance) - np.abs(self.exact)) / np.abs(self.exact)
        return float(np.sqrt(np.mean((rel[ok] / self.random_error()[ok]) ** 2)))

    def to_json(self) -> dict[str, Any]:
        """The posture's entry of the vibration summary.

        Returns
        -------
        dict
            ``coherence_above_0.9`` (:attr:`coherence_share`),
            ``magnitude_error_over_bound_rms``, ``skip_periods``.
        """
        return {
            "coherence_above_0.9": self.coherence_share,
            "magnitude_error_over_bound_rms": self.magnitude_error_over_bound_rms,
            "skip_periods": self.skip_periods,
        }

    def with_static_model(self, model: RobotModel) -> PostureRecord:
        """The record with the Jacobians of another static model (same test, same truth).

        Parameters
        ----------
        model : RobotModel
            E.g. a static fit with compliance terms: the Jacobian is taken where it
            sags under :attr:`gravity` (:func:`bench.vibration.calibration.posture_jacobians`).

        Returns
        -------
        PostureRecord
        """
        g = np.zeros(3) if self.gravity is None else self.gravity
        theta = a4_posture_plan()[self.posture - 1]
        J, tilt, J0 = posture_jacobians(model, theta, self.names, g)
        return replace(
            self, jacobian=J, tilt=tilt, structure=J0, static_jacobian=None, static_tilt=None
        )


def measure_posture(
    robot: RobotModel,
    static_model: RobotModel,
    posture: int,
    exc: Excitation,
    rng: np.random.Generator,
    *,
    names: tuple[str, ...],
    compliance: tuple | None = None,
    servo=None,
    path: str | Path | None = None,
    resume: bool = False,
    seed: int = 0,
    with_truth: bool = False,
    noise: bool = True,
) -> PostureRecord:
    """Shaker test at one posture and everything the decomposition needs of it.

    Parameters
    ----------
    robot : RobotModel
        The robot the rig is built on (its true geometry).
    static_model : RobotModel
        The static identification whose Jacobian the decomposition uses; with
        compliance terms and a mass table, at the posture it sags to under the
        rig's gravity (:func:`bench.vibration.calibration.posture_jacobians`).
    posture : int
        Static plan posture number (1-based).
    exc : Excitation
    rng : numpy.random.Generator
        Drawn from only when the test is run.
    names : tuple of str
        Parameters of the Jacobian columns (and of the truth).
    compliance : tuple of CompliantJoint, optional
        Compliant joints of the dynamic model (default: the rig's).
    servo : ServoSettings, optional
    path : str or Path, optional
        FRF file of the test: written after a run, read instead of running
        when ``resume`` and it exists.
    resume : bool
    seed : int
        Recorded in the FRF file.
    with_truth : bool
        Also compute the true parameter vibrations (the linearized model).
    noise : bool
        Instrument noise in the test (off: the exact FRF up to nonlinearity).

    Returns
    -------
    PostureRecord
    """
    theta = a4_posture_plan()[posture - 1]
    kw = {} if compliance is None else {"compliance": compliance}
    rig = build_rig(robot, theta, accelerometers=EE_ACCELEROMETER, servo=servo, **kw)
    lin = linear_model(rig)
    path = None if path is None else Path(path)
    if resume and path is not None and path.exists():
        rec = PostureRecord.from_file(posture, path)
    else:
        test = run_test(rig, exc, rng, lin=lin, noise=noise)
        if path is not None:
            save_frf(test, path, seed=seed)
        rec = PostureRecord.from_test(posture, test)
    f = rec.freq_hz
    J, tilt, J0 = posture_jacobians(static_model, theta, names, rig.model.opt.gravity)
    return PostureRecord(
        rec.posture,
        f,
        rec.outputs,
        rec.inertance,
        rec.coherence,
        rec.exact,
        rec.n_averages,
        rec.skip_periods,
        receptance=world_receptance(rec.inertance, rec.outputs, f, rig),
        jacobian=J,
        truth=parameter_truth(rig, lin, f, names) if with_truth else None,
        names=tuple(names),
        noise=rec.noise,
        rotation=site_rotation(rig),
        tilt=tilt,
        structure=J0,
        gravity=np.array(rig.model.opt.gravity),
    )


def frf_path(folder: str | Path, tag: str, posture: int) -> Path:
    """The FRF file of a posture's test in a session's folder: ``<tag>-<posture:02d>.npz``.

    Parameters
    ----------
    folder : str or Path
    tag : str
    posture : int
        Static plan posture number (1-based).

    Returns
    -------
    Path
        The raw data a history record references by content
        (:class:`calib.history.RawFile`).
    """
    return Path(folder) / f"{tag}-{posture:02d}.npz"


def vibration_session(
    robot: RobotModel,
    static_model: RobotModel,
    postures: Sequence[int],
    exc: Excitation,
    rng: np.random.Generator,
    *,
    names: tuple[str, ...],
    compliance: tuple | None = None,
    servo=None,
    folder: str | Path | None = None,
    tag: str = "posture",
    resume: bool = False,
    seed: int = 0,
    with_truth: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[PostureRecord]:
    """The shaker tests of one session, posture by posture (:func:`measure_posture`).

    Parameters
    ----------
    robot, static_model, exc, rng, names, compliance, servo, resume, seed, with_truth
        As in :func:`measure_posture`.
    postures : sequence of int
        Static plan posture numbers, tested in this order.
    folder : str or Path, optional
        Where the FRF files ``<tag>-<posture:02d>.npz`` go (none written without it).
    tag : str
    progress : callable, optional
        Called with ``"<tag> <k>"`` before each posture.

    Returns
    -------
    list of PostureRecord
        One per posture, in order.
    """
    out = []
    for k in postures:
        if progress:
            progress(f"{tag} {k}")
        path = None if folder is None else frf_path(folder, tag, k)
        out.append(
            measure_posture(
                robot,
                static_model,
                k,
                exc,
                rng,
                names=names,
                compliance=compliance,
                servo=servo,
                path=path,
                resume=resume,
                seed=seed,
                with_truth=with_truth,
            )
        )
    return out
