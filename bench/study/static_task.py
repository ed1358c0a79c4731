"""One virtual static calibration: truth drawn, data simulated, identified, checked.

:func:`run_static_task` works for any robot described by a
:class:`bench.study.robots.RobotSetup`:

1. **truth**: :func:`bench.static.synthetic.perturb` of the nominal model,
   and the held-out postures (uniform in the joint travel), from the
   ``"truth"`` stream of (robot, replicate): every plan and noise level of
   a replicate calibrates the same robot (common random numbers);
2. **plan**: the robot's reference plan thinned evenly to ``n_postures``
   (the A4: thesis Appendix B), a uniform plan
   (:func:`bench.static.plans.uniform_plan`) or an observability-optimal one
   (:func:`calib.static.plan_design.optimal_plan` from uniform candidates,
   scored on the automatic base set at the nominal values), from the
   ``"plan"`` stream;
3. **data**: the MuJoCo static lab (:func:`bench.static.experiments.collect_run`,
   run I: servos, backlash, warm-up, compliance under gravity, the CMA) or
   exact kinematics with Gaussian CMA noise (:mod:`bench.static.synthetic`),
   with gross errors on a fraction of the points, from the ``"noise"`` stream
   of all coordinates;
4. **identification** (:func:`calib.static.identify.identify`) from the
   nominal model with the lab's noise declared, and again from the
   noise-free data of the same postures (the *expected* estimate,
   docs/design.md "Validation against truth");
5. **validation**: held-out RMS before and after against the exact
   positions, the noise floor from the covariance, ``z`` of every estimate.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bench.study.design import Task
from bench.study.records import EstimateRow, StaticMetrics
from bench.study.robots import RobotSetup, robot_setup
from calib.errors import CalibInputError
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel

__all__ = ["check_static_task", "run_static_task", "task_plan"]

UM = 1e-6

#: the streams' coordinates (besides the replicate)
TRUTH_KEYS = ("robot", "holdout")
PLAN_KEYS = ("robot", "plan", "n_postures", "markers", "candidates", "holdout")


def _sites(setup: RobotSetup, markers: int) -> tuple[str, ...]:
    names = tuple(s.name for s in setup.nominal.sites)
    return names if markers == 0 else names[:markers]


def check_static_task(task: Task) -> None:
    """Refuse settings this task's robot cannot run, before any work.

    Raises
    ------
    CalibInputError
        Naming the setting and the robot.
    """
    s = task.settings
    setup = robot_setup(s["robot"], task.robots)
    n_sites = len(setup.nominal.sites)
    if n_sites == 0:
        raise CalibInputError(f"robot {setup.name!r}: the model has no sites to measure")
    if s["markers"] > n_sites:
        raise CalibInputError(
            f"markers: robot {setup.name!r} has {n_sites} sites, got markers = {s['markers']}"
        )
    if s["plan"] == "thesis":
        ref = setup.reference_plan
        if ref is None:
            raise CalibInputError(
                f"plan 'thesis': robot {setup.name!r} has no reference plan "
                f"(give plan = 'file.csv' in [robots.{setup.name}])"
            )
        if s["n_postures"] > len(ref):
            raise CalibInputError(
                f"n_postures: the reference plan of {setup.name!r} has {len(ref)} postures, "
                f"got {s['n_postures']}"
            )
    if s["plan"] == "optimal" and s["n_postures"] > s["candidates"]:
        raise CalibInputError(
            f"n_postures: an optimal plan chooses from {s['candidates']} candidates, "
            f"got {s['n_postures']}"
        )
    if s["params"] != "auto":
        from calib.static.selection import parse_selection

        parse_selection(setup.nominal, s["params"])


def task_plan(task: Task, setup: RobotSetup, sites: tuple[str, ...]) -> np.ndarray:
    """The calibration postures of a task, shape (n_postures, n_joints) [rad, m]."""
    from bench.static.plans import uniform_plan

    s = task.settings
    n = s["n_postures"]
    if s["plan"] == "thesis":
        ref = setup.reference_plan
        assert ref is not None  # check_static_task
        return ref[np.round(np.linspace(0, len(ref) - 1, n)).astype(int)]
    rng = task.rng("plan", PLAN_KEYS)
    if s["plan"] == "uniform":
        return uniform_plan(rng, n, setup.limits)
    from calib.static.plan_design import automatic_base_set, optimal_plan

    cand = uniform_plan(rng, s["candidates"], setup.limits)
    est = automatic_base_set(setup.nominal, cand, sites=sites)
    return optimal_plan(setup.nominal, cand, n, est, sites=sites, rng=rng).theta


def _simulate(task: Task, setup: RobotSetup, truth, theta, hold, sites, rng):
    """Noisy data, noise-free data, exact held-out points, effective truth, noise model."""
    s = task.settings
    sigma = s["noise_um"] * UM
    if s["lab"] == "kinematic":
        from bench.static.synthetic import measure_sites, readings_for_postures

        V = readings_for_postures(truth, theta)
        data = measure_sites(truth, V, rng, noise=sigma, sites=sites)
        exact = measure_sites(truth, V, rng, noise=0.0, sites=sites)
        Vh = readings_for_postures(truth, hold)
        labels = [f"h{i + 1}" for i in range(len(hold))]
        held = measure_sites(truth, Vh, rng, noise=0.0, sites=sites, labels=labels)
        return data, exact, held, truth, NoiseModel(position=sigma)
    from bench.static.experiments import RunSpec, collect_run
    from bench.static.lab import CMA, StaticLab

    lab = StaticLab(
        truth=truth,
        controller=setup.nominal,
        cma=CMA(noise=sigma),
        servo=setup.servo,  # type: ignore[arg-type]
        compliance=setup.compliance,
    )
    run = collect_run(lab, RunSpec("I", "study task"), rng, plan=theta, holdout=hold)

    def keep(m: MeasurementSet) -> MeasurementSet:
        return m.subset(np.isin(np.array(m.site), sites))

    jitter = None if setup.servo is None else setup.servo.jitter  # type: ignore[attr-defined]
    noise = NoiseModel(position=sigma, joints=jitter)
    return keep(run.data), keep(run.data_exact), keep(run.holdout_exact), run.effective_truth, noise


def _inject(data: MeasurementSet, rng, fraction: float, size: float) -> tuple[MeasurementSet, int]:
    n = round(fraction * len(data))
    if n == 0:
        return data, 0
    idx = rng.choice(len(data), size=n, replace=False)
    u = rng.standard_normal((n, 3))
    pos = data.position.copy()
    pos[idx] += size * u / np.linalg.norm(u, axis=1, keepdims=True)
    return replace(data, position=pos), n


def run_static_task(task: Task) -> tuple[StaticMetrics, tuple[EstimateRow, ...]]:
    """Run one static calibration task.

    Parameters
    ----------
    task : Task
        Of kind ``"static"`` (settings: :data:`bench.study.spec.STATIC_SETTINGS`).

    Returns
    -------
    StaticMetrics
    tuple of EstimateRow
        One per estimated parameter, in the model's order [SI].
    """
    from bench.static.synthetic import PerturbationSizes, perturb
    from calib.static.identify import identify
    from calib.static.plan_design import plan_jacobian
    from calib.static.results import position_errors

    s = task.settings
    setup = robot_setup(s["robot"], task.robots)
    nominal = setup.nominal
    sites = _sites(setup, s["markers"])
    t_rng = task.rng("truth", TRUTH_KEYS)
    sizes = setup.perturbation or PerturbationSizes()
    truth = perturb(nominal, t_rng, sizes)  # type: ignore[arg-type]
    lim = setup.limits
    hold = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * t_rng.random((s["holdout"], nominal.n_joints))
    theta = task_plan(task, setup, sites)
    rng = task.rng("noise")
    data, exact, held, eff, noise = _simulate(task, setup, truth, theta, hold, sites, rng)
    sigma = s["noise_um"] * UM
    data, n_out = _inject(data, rng, s["outliers"], s["outlier_size"] * sigma)
    params = None if s["params"] == "auto" else s["params"]
    res = identify(nominal, data, params=params, noise=noise, loss=s["loss"])
    expected = identify(nominal, exact, params=res.estimated, noise=noise)
    e0 = position_errors(nominal, held)
    e1 = position_errors(res.model, held)
    _labels, _index, Vh = held.postures()
    J = plan_jacobian(res.model, res.model.joint_values(Vh), res.estimated, sites=sites)
    floor = float(np.sqrt(np.sum(J * (J @ res.covariance)) / (len(J) // 3)))
    x, xe, xt = res.model.vector(), expected.model.vector(), eff.vector()
    rows, zs, cols = [], [], []
    for col, idx in enumerate(res.estimated):
        sd = float(res.std[col])
        rows.append(
            EstimateRow(
                nominal.parameters[idx].name, float(x[idx]), float(xe[idx]), float(xt[idx]), sd
            )
        )
        if res.identifiability.identifiable[col] and np.isfinite(sd) and sd > 0:
            zs.append(abs(x[idx] - xe[idx]) / sd)
            cols.append(col)
    z2 = float("nan")
    if cols:
        # in units of the standard errors: the correlation matrix is well scaled
        est = np.array(res.estimated)[cols]
        sd = res.std[cols]
        dz = (x[est] - xe[est]) / sd
        corr = res.covariance[np.ix_(cols, cols)] / np.outer(sd, sd)
        z2 = float(dz @ np.linalg.solve(corr, dz))
    metrics = StaticMetrics(
        holdout_rms_before=float(np.sqrt(np.mean(e0**2))),
        holdout_rms_after=float(np.sqrt(np.mean(e1**2))),
        holdout_max_after=float(np.max(e1)),
        noise_floor=floor,
        rank=int(res.identifiability.rank),
        n_estimated=len(res.estimated),
        iterations=len(res.iterations) - 1,
        converged=bool(res.converged),
        outliers_injected=n_out,
        outliers_flagged=len(res.outliers),
        chi2_p=float("nan") if res.noise_check is None else float(res.noise_check.p_value),
        max_abs_z=float(max(zs, default=float("nan"))),
        z2=z2,
        z2_dof=len(cols),
    )
    return metrics, tuple(rows)
