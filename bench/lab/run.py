"""``calbench lab``: a virtual static calibration of any URDF arm, checked against its truth.

``run_lab(robot_file, tip, markers, out_dir, config)``:

1. imports the nominal robot (:func:`calib.io.urdf.read_urdf`, markers as sites
   on the tip link) and writes it as ``model.toml``;
2. draws the true robot (:func:`bench.lab.perturb.perturb_robot`: every joint
   origin, the base placement in the instrument frame, the marker tool on the
   tip, the joint offsets and optionally the gains, with the stated spreads)
   and writes it as ``truth.urdf`` (registration as two fixed joints,
   ``calbench_base_placement`` and ``calbench_tool_placement``) and
   ``truth.json`` (the URDF quantities, and every calib parameter by name,
   from importing ``truth.urdf``);
3. measures the markers at ``config.postures`` postures uniform in the joint
   limits, and at ``config.holdout`` further ones, with MuJoCo's URDF compiler
   as the truth simulator and the instrument's noise model (``data.csv``,
   ``holdout.csv``: the calib CSV with the instrument's point weights;
   ``data-table.csv``: the same calibration points one row per posture,
   :mod:`calib.io.measurements_table`, without weights);
4. identifies with the automatic base set and the declared noise
   (``result.json``, the ``calbench calibrate`` contract) and writes the
   calibrated robot as URDF (``calibrated.urdf``, :func:`calib.io.urdf.write_urdf`
   of the nearest unit-gain model), whose held-out error MuJoCo's URDF compiler
   measures (:class:`LabExport`);
5. validates against the truth (:class:`LabValidation`, ``summary.json``):
   held-out error against the exact marker positions, before and after, with
   the tolerance that the covariance of the estimates implies; the residual
   chi-square against the declared noise; the estimates against the same
   identification on exact data, in units of their standard errors;
   ``heldout-error.png`` shows the held-out errors before and after; what the
   data determine of the two registrations
   (:func:`calib.static.registration.registration_verdicts`) is in
   ``summary.json`` too.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from bench.lab.instruments import Instrument, make_instrument
from bench.lab.perturb import Spreads, TrueRobot, perturb_robot
from bench.lab.truth import Marker, TruthSimulator, registered_urdf
from bench.lab.urdf_chain import UrdfChain, read_chain
from bench.lab.validation import LabValidation, validate_lab
from bench.labels import HELDOUT_EXACT
from calib.errors import CalibInputError
from calib.io import write_json, write_measurement_table, write_measurements, write_model
from calib.io.atomic import atomic_write_text
from calib.kinematics.model import RobotModel
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.static.registration import registration_verdicts
from calib.static.results import holdout_check, parameter_values, result_record
from calib.version import code_version

__all__ = [
    "LabConfig",
    "LabResult",
    "import_robot",
    "measurement_set",
    "run_lab",
    "sample_postures",
]


@dataclass(frozen=True)
class LabConfig:
    """Settings of a lab run.

    Attributes
    ----------
    instrument : {"tracker", "mocap", "cma"}
    postures : int
        Calibration postures.
    holdout : int
        Held-out postures.
    seed : int
        Seed of the one random generator (truth, postures, noise).
    spreads : Spreads
        Standard deviations of the truth; ``gains=True`` sets ``spreads.gain``
        to 1e-4 when it is 0.
    gains : bool
        Perturb the joint gains too.
    """

    instrument: str = "tracker"
    postures: int = 60
    holdout: int = 30
    seed: int = 20261217
    spreads: Spreads = field(default_factory=Spreads)
    gains: bool = False

    def __post_init__(self) -> None:
        make_instrument(self.instrument)
        if self.postures < 1 or self.holdout < 1:
            raise ValueError("postures and holdout: expected at least 1 each")


@dataclass(frozen=True)
class LabExport:
    """The calibrated robot as a URDF (``calibrated.urdf``), evaluated by MuJoCo's compiler.

    Attributes
    ----------
    holdout_rms : float
        RMS 3-D marker error [m] at the held-out postures of the exported file
        fed the readings, against the exact positions.
    notes : tuple of str
        What the file could not hold (gains ``k != 1``: the nearest file).
    """

    holdout_rms: float
    notes: tuple[str, ...]

    def line(self) -> str:
        """One line for people."""
        rms = f"{self.holdout_rms * 1e3:.3g} mm"
        nearest = (
            f"; nearest file, {len(self.notes)} gain(s) not representable" if self.notes else ""
        )
        return f"exported calibrated.urdf: {HELDOUT_EXACT} {rms} by MuJoCo's URDF compiler{nearest}"


@dataclass(frozen=True, eq=False)
class LabResult:
    """Everything a lab run produced.

    Attributes
    ----------
    config : LabConfig
    nominal, truth_model : RobotModel
        The imported nominal robot and the truth in the same parameters.
    robot : TrueRobot
        The truth as URDF quantities (what MuJoCo simulated).
    instrument : Instrument
    noise : NoiseModel
        The declared noise of the identification.
    data, holdout, holdout_exact : MeasurementSet
        Calibration points, held-out points as measured and exactly.
    result, expected : CalibrationResult
        The identification, and the same selection on exact data.
    validation : LabValidation
    export : LabExport
        The calibrated robot written as URDF and checked by MuJoCo.
    timing : dict
        Seconds spent in MuJoCo, the identification and the files (``timing.json``).
    """

    config: LabConfig
    nominal: RobotModel
    truth_model: RobotModel
    robot: TrueRobot
    instrument: Instrument
    noise: NoiseModel
    data: MeasurementSet
    holdout: MeasurementSet
    holdout_exact: MeasurementSet
    result: CalibrationResult
    expected: CalibrationResult
    validation: LabValidation
    export: LabExport
    timing: dict

    @property
    def registration(self) -> tuple[str, ...]:
        """What the data determine of the instrument placement and the tool (in words)."""
        rep = self.result.base_selection
        return () if rep is None else registration_verdicts(rep, self.nominal)

    def summary_line(self) -> str:
        """One line: held-out error before and after, tolerance, chi-square, verdict."""
        v, mm = self.validation, 1e3
        return (
            f"lab: {self.nominal.name}, {self.instrument.name}, {self.config.postures} postures: "
            f"{HELDOUT_EXACT} {v.holdout_rms_before * mm:.4g} -> {v.holdout_rms_after * mm:.3g} mm "
            f"(expected {v.holdout_rms_expected * mm:.3g} mm from the covariance, tolerance "
            f"{v.holdout_tolerance * mm:.3g} mm); chi2 {v.chi2:.1f} / {v.dof} (p {v.p_value:.3f}); "
            f"max |z| vs exact-data fit {v.max_abs_z:.2f}; "
            + ("validated" if v.passed else "NOT validated: " + "; ".join(v.failures))
        )


def sample_postures(chain: UrdfChain, rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint readings uniform within the joint limits (5 % margin), shape (n, n_joints).

    Continuous joints and ranges wider than a turn are drawn in ``[-pi, pi]``;
    prismatic joints without limits in ``[-0.1, 0.1]`` m.

    Parameters
    ----------
    chain : UrdfChain
    rng : numpy.random.Generator
    n : int

    Returns
    -------
    array, shape (n, n_joints)
    """
    lo, hi = [], []
    for j in chain.movable:
        default = (-0.1, 0.1) if j.kind == "prismatic" else (-np.pi, np.pi)
        a, b = j.limits if j.limits is not None and j.limits[1] > j.limits[0] else default
        if j.kind != "prismatic" and b - a > 2 * np.pi:
            a, b = -np.pi, np.pi
        m = 0.05 * (b - a)
        lo.append(a + m)
        hi.append(b - m)
    return rng.uniform(lo, hi, (n, len(lo)))


def import_robot(
    path: str | Path, tip: str, markers: tuple[Marker, ...], base: str | None = None
) -> RobotModel:
    """The robot of a URDF file as a calib model with the markers as sites on the tip.

    Parameters
    ----------
    path : str or Path
    tip : str
        Tip link (the markers' frame).
    markers : tuple of Marker
    base : str, optional
        Base link (default the root).

    Returns
    -------
    RobotModel
    """
    from calib.io.robot_tree import SiteRequest
    from calib.io.urdf import read_urdf

    sites = [SiteRequest(m.name, tuple(float(x) for x in m.xyz)) for m in markers]
    return read_urdf(path, base=base, tip=tip, sites=sites)


def measurement_set(
    V: np.ndarray, P: np.ndarray, markers: tuple[Marker, ...], weights: np.ndarray | None
) -> MeasurementSet:
    """Calibration points of marker positions, postures labelled ``1 .. N``.

    Parameters
    ----------
    V : array, shape (N, n)
        Joint readings.
    P : array, shape (N, n_markers, 3)
        Marker positions [m].
    markers : tuple of Marker
    weights : array, shape (N, n_markers) or (N * n_markers,), optional
        Point weights.

    Returns
    -------
    MeasurementSet
        One point per posture and marker, posture-major.
    """
    N, k = P.shape[:2]
    return MeasurementSet(
        tuple(str(q + 1) for q in range(N) for _ in range(k)),
        tuple(m.name for m in markers) * N,
        np.repeat(V, k, axis=0),
        P.reshape(N * k, 3),
        weight=None if weights is None else weights.reshape(N * k),
    )


def _check_marker_names(chain: UrdfChain, markers: tuple[Marker, ...]) -> None:
    """Markers become links of the exported URDF: their names must be new ones."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(chain.text)
    taken = {el.get("name") for el in [*root.findall("link"), *root.findall("joint")]}
    taken |= {"calbench_instrument", "calbench_tool", "calbench_base_placement"}
    taken.add("calbench_tool_placement")
    for m in markers:
        if m.name in taken or f"{m.name}_joint" in taken:
            raise CalibInputError(
                f"--site {m.name}: the name is already a link or joint of {chain.source}; "
                "markers become links of the exported URDF, so choose another name"
            )


def _export(
    model: RobotModel, path: Path, markers: tuple[Marker, ...], holdout_exact: MeasurementSet
) -> LabExport:
    """Write the nearest URDF of ``model`` and measure its held-out error with MuJoCo."""
    from bench.lab.truth import link_positions
    from calib.io.urdf import write_urdf
    from calib.kinematics.joint_chain import nearest_unit_gain

    writable, notes = nearest_unit_gain(model)
    write_urdf(writable, path, comment="calibrated by calbench lab; " + "; ".join(notes))
    joints = model.chain.joints if model.chain is not None else ()
    names = tuple(m.name for m in markers)
    _, index, V = holdout_exact.postures()
    got = link_positions(str(path), joints, names, V)  # (Q, k, 3), sites in marker order
    col = {n: i for i, n in enumerate(names)}
    pred = got[index, [col[s] for s in holdout_exact.site]]
    err = np.linalg.norm(pred - holdout_exact.position, axis=1)
    return LabExport(float(np.sqrt(np.mean(err**2))), tuple(notes))


def _truth_record(res: LabResult, robot_file: str) -> dict:
    return {
        "format": "calbench-truth/1",
        "code_version": code_version(),
        "seed": res.config.seed,
        "robot_file": robot_file,
        "units": {"length": res.truth_model.length_unit, "angle": res.truth_model.angle_unit},
        "parameters": parameter_values(res.truth_model),
        "urdf": res.robot.record(),
        "spreads": res.config.spreads.record(),
        "instrument": res.instrument.record(),
        "postures": res.config.postures,
        "holdout_postures": res.config.holdout,
        "note": "parameters: the truth in the model's parameters, from importing truth.urdf "
        "(the perturbed joint origins with the base and tool placements as fixed joints) "
        "with the true joint offsets (theta0) and gains (k); the marker positions were "
        "computed by MuJoCo from truth.urdf",
    }


def run_lab(
    robot_file: str | Path,
    tip: str,
    markers: tuple[Marker, ...],
    out_dir: str | Path,
    config: LabConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> LabResult:
    """Run the lab and write its folder (module docstring).

    Parameters
    ----------
    robot_file : str or Path
        A URDF.
    tip : str
        Tip link carrying the markers.
    markers : tuple of Marker
        Marker positions in the tip link's frame [m].
    out_dir : str or Path
        Folder to write (created if missing).
    config : LabConfig, optional
    progress : callable, optional
        Called with one line per stage.

    Returns
    -------
    LabResult
    """
    cfg = config or LabConfig()
    if cfg.gains and cfg.spreads.gain == 0:
        cfg = replace(cfg, spreads=replace(cfg.spreads, gain=1e-4))
    say = progress or (lambda msg: None)
    timing = {"mujoco_s": 0.0, "identification_s": 0.0}
    t_start = time.perf_counter()

    nominal = import_robot(robot_file, tip, markers)  # bad input fails here, before any output
    say(f"imported {robot_file}: {nominal.n_joints} joints up to {tip}, {len(markers)} markers")
    chain = read_chain(robot_file, tip, nominal.chain.base if nominal.chain else None)
    _check_marker_names(chain, markers)
    rng = np.random.default_rng(cfg.seed)
    robot = perturb_robot(chain, rng, cfg.spreads)
    truth_text = registered_urdf(robot)
    with tempfile.TemporaryDirectory() as tmp:  # nothing in out_dir until the run succeeded
        atomic_write_text(Path(tmp) / "truth.urdf", truth_text)
        truth_model = import_robot(
            Path(tmp) / "truth.urdf", "calbench_tool", markers, "calbench_instrument"
        )
    truth_model = replace(
        truth_model, theta0=robot.offsets.copy(), k=robot.gains * nominal.k, name=nominal.name
    )
    instrument = make_instrument(cfg.instrument)

    say(f"measuring {cfg.postures} + {cfg.holdout} postures with the {instrument.name} (MuJoCo)")
    t0 = time.perf_counter()
    sim = TruthSimulator(robot, markers)
    V = sample_postures(chain, rng, cfg.postures)
    V_h = sample_postures(chain, rng, cfg.holdout)
    P, P_h = sim.positions(V), sim.positions(V_h)
    flat, flat_h = P.reshape(-1, 3), P_h.reshape(-1, 3)
    w, w_h = instrument.weights(flat), instrument.weights(flat_h)
    data = measurement_set(V, instrument.read(flat, rng).reshape(P.shape), markers, w)
    exact = measurement_set(V, P, markers, w)
    holdout = measurement_set(V_h, instrument.read(flat_h, rng).reshape(P_h.shape), markers, w_h)
    holdout_exact = measurement_set(V_h, P_h, markers, None)
    timing["mujoco_s"] += time.perf_counter() - t0

    say("identifying (automatic base set, declared noise)")
    t0 = time.perf_counter()
    noise = NoiseModel(position=instrument.sigma0)
    try:
        res = identify(nominal, data, noise=noise)
        expected = identify(nominal, exact, params=res.estimated, noise=noise)
    except CalibInputError as e:  # e.g. too few postures for the parameters
        msg = e.message.removeprefix(f"{data.source}: ")
        raise CalibInputError(f"--postures {cfg.postures}: {msg}") from None
    timing["identification_s"] += time.perf_counter() - t0
    validation = validate_lab(res, expected, nominal, holdout_exact, noise)

    out = Path(out_dir)
    say(f"writing {out}")
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "truth.urdf", truth_text)
    write_model(nominal, out / "model.toml")
    write_measurements(data, nominal, out / "data.csv")
    write_measurements(holdout, nominal, out / "holdout.csv")
    write_measurement_table(data, nominal, out / "data-table.csv")
    record = result_record(
        res,
        holdout=holdout_check(nominal, res.model, holdout),
        inputs={"model": "model.toml", "data": "data.csv", "holdout": "holdout.csv"},
    )
    write_json(record, out / "result.json")
    export = _export(res.model, out / "calibrated.urdf", markers, holdout_exact)
    result = LabResult(
        cfg,
        nominal,
        truth_model,
        robot,
        instrument,
        noise,
        data,
        holdout,
        holdout_exact,
        res,
        expected,
        validation,
        export,
        timing,
    )
    write_json(_truth_record(result, Path(robot_file).name), out / "truth.json")
    from bench.lab.figure import plot_heldout_errors

    plot_heldout_errors(result, out / "heldout-error.png")
    timing["files_s"] = time.perf_counter() - t0
    timing["total_s"] = time.perf_counter() - t_start
    write_json(
        {
            "format": "calbench-lab-summary/1",
            "code_version": code_version(),
            "seed": cfg.seed,
            "line": result.summary_line(),
            "validation": validation.record(),
            "registration": list(result.registration),
            "export": {
                "file": "calibrated.urdf",
                "holdout_rms_m": export.holdout_rms,
                "notes": list(export.notes),
            },
        },
        out / "summary.json",
    )
    write_json(timing, out / "timing.json")  # apart: the other files repeat byte for byte
    return result
