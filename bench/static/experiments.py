"""Virtual static experiments of thesis section 2.3.5.2 on the MuJoCo A4.

Preliminary runs (CMA repeatability, warm-up drift, robot repeatability with
one-way and random approach) and calibration data collection runs I-IV:

- I: baseline, zeroed and measured after warm-up;
- II: the CMA zero moved, otherwise as I;
- III: as II but the robot zeroed cold and measured after warm-up;
- IV: as II with a 5 lb horizontal force at the end effector during all
  measurements.

Each run returns its data (calibration plan and held-out postures) with the
noise of the instruments, the same data without noise (the "expected
effect" of docs/design.md: what the identification finds from exact data with the
same physics), and the effective true rigid parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from bench.robot.a4 import a4_posture_plan, a4_random_postures
from bench.static.lab import WARM, Load, StaticLab
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.units import INCH, LBF

__all__ = [
    "CalibrationRun",
    "Repeatability",
    "RunSpec",
    "WarmupDrift",
    "cma_repeatability",
    "collect_run",
    "robot_repeatability",
    "thesis_runs",
    "warmup_drift",
]


#: the thesis' run II moves the CMA zero "by a small amount"
DEFAULT_CMA_SHIFT = np.array([0.050, -0.030, 0.020]) * INCH
#: Figure 2.7 shows the 5 lb force horizontal; its direction in the CMA frame is ours
DEFAULT_LOAD = Load(force=np.array([5.0 * LBF, 0.0, 0.0]))


@dataclass(frozen=True)
class Repeatability:
    """Scatter of repeated measurements of one commanded posture (per posture).

    Attributes
    ----------
    std : array, shape (n_postures, 3)
        Standard deviation per axis [m].
    max_deviation : array, shape (n_postures,)
        Largest distance of a repeat from the mean position [m]: the "+/-"
        figure an experimenter quotes.
    iso_rp : array, shape (n_postures,)
        ISO 9283 positional repeatability, mean distance + 3 std of the distances [m].
    repeats : int
    """

    std: np.ndarray
    max_deviation: np.ndarray
    iso_rp: np.ndarray
    repeats: int

    @property
    def pooled_std(self) -> float:
        """RMS of the per-axis standard deviations [m]: the declared noise per coordinate."""
        return float(np.sqrt(np.mean(self.std**2)))

    @classmethod
    def from_samples(cls, p: np.ndarray) -> Repeatability:
        """From positions ``p`` of shape (n_postures, repeats, 3)."""
        dev = p - p.mean(axis=1, keepdims=True)
        dist = np.linalg.norm(dev, axis=2)
        return cls(
            p.std(axis=1, ddof=1),
            dist.max(axis=1),
            dist.mean(axis=1) + 3 * dist.std(axis=1, ddof=1),
            p.shape[1],
        )


def _reference_postures(n: int) -> np.ndarray:
    return a4_posture_plan()[:: max(1, 36 // n)][:n]


def cma_repeatability(
    lab: StaticLab,
    rng: np.random.Generator,
    *,
    n_postures: int = 5,
    repeats: int = 20,
    site: str = "ball1",
) -> Repeatability:
    """A fixed end-effector position measured repeatedly at several postures.

    The robot stays put: only the CMA's scatter is seen.
    """
    theta = _reference_postures(n_postures)
    fixed = lab.measure(theta, rng, sites=(site,), noise=False).position
    p = np.stack([lab.cma.read(fixed, rng) for _ in range(repeats)], axis=1)
    return Repeatability.from_samples(p)


def robot_repeatability(
    lab: StaticLab,
    rng: np.random.Generator,
    *,
    approach: str,
    n_postures: int = 5,
    repeats: int = 20,
    site: str = "ball1",
) -> Repeatability:
    """Return to each reference posture from random postures, measure each time."""
    theta = _reference_postures(n_postures)
    p = np.empty((n_postures, repeats, 3))
    for r in range(repeats):
        p[:, r] = lab.measure(theta, rng, sites=(site,), approach=approach).position
    return Repeatability.from_samples(p)


@dataclass(frozen=True)
class WarmupDrift:
    """End-effector position over hours from a cold start, re-zeroed before each reading.

    Attributes
    ----------
    t_s : array, shape (m,)
    displacement : array, shape (m, 3)
        Measured position minus the last (warm) one [m].
    time_constant_s : float
        Fitted first-order time constant [s].
    """

    t_s: np.ndarray
    displacement: np.ndarray
    time_constant_s: float

    @property
    def max_error(self) -> float:
        """Largest distance from the warm position [m]: the thesis' "+/- 0.010 in"."""
        return float(np.max(np.linalg.norm(self.displacement, axis=1)))


def warmup_drift(
    lab: StaticLab,
    rng: np.random.Generator,
    *,
    hours: float = 6.0,
    interval_s: float = 900.0,
    repeats: int = 10,
    site: str = "ball1",
) -> WarmupDrift:
    """The thesis' warm-up run: cycle off and on, re-zero, go to the reference, measure.

    Each reading is the mean of ``repeats`` returns to the reference: one
    reading alone scatters by the robot's repeatability, comparable to the
    drift itself.
    """
    theta = np.repeat(_reference_postures(1), repeats, axis=0)
    t = np.arange(0.0, hours * 3600 + 1e-9, interval_s)
    p = np.array(
        [lab.measure(theta, rng, t_meas=ti, t_zero=ti, sites=(site,)).position.mean(0) for ti in t]
    )
    disp = p - p[-1]
    # first-order growth from the cold position: |p(t) - p(0)| = D (1 - exp(-t / tau))
    from scipy.optimize import curve_fit

    dist = np.linalg.norm(p - p[0], axis=1)
    try:
        (_, tau), _ = curve_fit(
            lambda x, D, tau: D * (1 - np.exp(-x / tau)),
            t,
            dist,
            p0=(dist.max(), t[-1] / 4),
            bounds=([0, 1.0], [np.inf, 1e6]),
        )
    except RuntimeError:
        tau = np.nan
    return WarmupDrift(t, disp, float(tau))


@dataclass(frozen=True)
class RunSpec:
    """How a calibration data collection run is made."""

    name: str
    description: str
    cma_shift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t_zero: float = WARM
    t_meas: float = WARM
    load: Load | None = None


def thesis_runs(
    cma_shift: np.ndarray = DEFAULT_CMA_SHIFT, load: Load = DEFAULT_LOAD
) -> tuple[RunSpec, ...]:
    """Runs I-IV of section 2.3.5.2."""
    return (
        RunSpec("I", "baseline: zeroed and measured after warm-up"),
        RunSpec("II", "CMA zero shifted", cma_shift=cma_shift),
        RunSpec(
            "III",
            "CMA zero shifted; zeroed cold, measured after warm-up",
            cma_shift=cma_shift,
            t_zero=0.0,
        ),
        RunSpec(
            "IV",
            "CMA zero shifted; 5 lb horizontal force at the end effector",
            cma_shift=cma_shift,
            load=load,
        ),
    )


@dataclass(frozen=True, eq=False)
class CalibrationRun:
    """Data of one calibration run.

    Attributes
    ----------
    spec : RunSpec
    data, holdout : MeasurementSet
        With instrument noise (the files a lab would write).
    data_exact, holdout_exact : MeasurementSet
        The same postures without jitter or CMA noise.
    effective_truth : RobotModel
        True rigid parameters in the (shifted) CMA frame at measurement time.
    """

    spec: RunSpec
    data: MeasurementSet
    holdout: MeasurementSet
    data_exact: MeasurementSet
    holdout_exact: MeasurementSet
    effective_truth: RobotModel


def _shifted(model: RobotModel, shift: np.ndarray) -> RobotModel:
    shape = model.shape.copy()
    shape[0, :3] -= shift  # the base as the moved CMA sees it
    return replace(model, shape=shape)


def collect_run(
    lab: StaticLab,
    spec: RunSpec,
    rng: np.random.Generator,
    *,
    plan: np.ndarray | None = None,
    holdout: np.ndarray | None = None,
    n_holdout: int = 30,
) -> CalibrationRun:
    """Measure a run's calibration postures and held-out postures."""
    lab_r = replace(lab, cma=replace(lab.cma, zero_shift=np.asarray(spec.cma_shift, float)))
    plan = a4_posture_plan() if plan is None else plan
    held = a4_random_postures(rng, n_holdout) if holdout is None else holdout
    kw = dict(t_meas=spec.t_meas, t_zero=spec.t_zero, load=spec.load)
    labels = [f"h{i + 1}" for i in range(len(held))]
    data = lab_r.measure(plan, rng, **kw)
    hold = lab_r.measure(held, rng, labels=labels, **kw)
    exact = lab_r.measure(plan, rng, noise=False, **kw)
    hold_exact = lab_r.measure(held, rng, noise=False, labels=labels, **kw)
    eff = _shifted(lab.effective_truth(t_meas=spec.t_meas, t_zero=spec.t_zero), spec.cma_shift)
    if lab.servo is not None and lab.servo.approach == "one-way":
        # a one-way approach always leaves the links half the lost motion ahead
        eff = replace(eff, theta0=eff.theta0 + 0.5 * lab.servo.backlash)
    return CalibrationRun(spec, data, hold, exact, hold_exact, eff)
