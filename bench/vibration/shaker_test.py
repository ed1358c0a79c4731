"""A shaker test on the simulated robot: periodic random excitation, rollout, acquisition, FRFs.

One test = one posture, one shaker orientation, one amplifier gain, servos on
or off. The excitation is a random-phase multisine on the DFT grid of the
analyser (several realizations of several periods each); the amplifier has
a 3 Hz low-frequency half-power point and a gain setting in dB; the shaker
drives the robot through its stinger; MuJoCo's ``rollout`` integrates all
realizations; the accelerometers read the specific force of the simulated
motion (:mod:`bench.vibration.accelerometer`); the load cell and the
accelerometers are read through the acquisition chain
(:mod:`bench.vibration.daq`); the FRFs come from the robust method
(:func:`calib.frf.robust.estimate_frf_realizations`). The same model
linearized at the test's equilibrium gives the exact FRF of every
measurement (:func:`exact_inertance`).

Transient: the periods skipped per realization follow
``exp(-sigma_min n T) < tol`` with ``sigma_min`` the slowest modal decay
rate ``min(zeta omega)`` of the linearized model (docs/facts.md).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from bench.dynamics import LinearModel
from bench.robot.statics import check_finite_state
from bench.vibration.accelerometer import AccelerometerRows, specific_force
from bench.vibration.daq import ACCELEROMETER, LOAD_CELL, Transducer, acquire
from bench.vibration.excitation import multisine, transient_periods
from bench.vibration.rig_geometry import REFERENCE_NODE, rig_geometry
from bench.vibration.rig_linear import (
    exact_inertance,
    linear_model,
    rest_sensordata,
    slowest_decay,
)
from bench.vibration.steady_start import periodic_states, periodicity_error
from calib.frf.estimate import FRFEstimate
from calib.frf.robust import NoiseDistortion, estimate_frf_realizations
from calib.frf.uff_geometry import UFFGeometry

__all__ = [
    "REFERENCE_NODE",
    "START",
    "Excitation",
    "Rig",
    "ShakerRecording",
    "amplifier_response",
    "exact_inertance",
    "linear_model",
    "rest_sensordata",
    "rig_geometry",
    "rollout_cpu_s",
    "rollout_model",
    "run_test",
    "slowest_decay",
]

#: initial states of :attr:`Excitation.start`
START = ("rest", "steady")

#: process CPU seconds spent in ``rollout`` by :func:`run_test` so far (one cell: no global)
_ROLLOUT_CPU_S = [0.0]


def rollout_cpu_s() -> float:
    """CPU time spent inside MuJoCo's ``rollout`` by every :func:`run_test` of the process [s].

    The simulation floor of a job: :class:`bench.stages.StageClock` reports the
    difference over each stage.

    Returns
    -------
    float
        Process CPU seconds (user + system), accumulated since import.
    """
    return _ROLLOUT_CPU_S[0]


@dataclass(frozen=True)
class Excitation:
    """Periodic random excitation and analyser settings.

    Attributes
    ----------
    f_min, f_max : float
        Excited band [Hz].
    fs : float
        Analyser sample rate [Hz] (the simulation runs ``decimation`` times faster).
    decimation : int
        Simulation steps per analyser sample.
    period_s : float
        Period of the multisine, ``1 / resolution`` [s].
    n_periods : int
        Measured periods per realization.
    n_realizations : int
        Realizations (independent random-phase multisines).
    skip_tol : float
        Transient criterion ``exp(-sigma_min n T) < skip_tol``.
    rms_v : float
        RMS of the signal generator output [V].
    gain_db : float
        Amplifier gain setting [dB] (thesis: -4.8, -9.3, -17.0).
    amp_cutoff_hz : float
        Amplifier low-frequency half-power point [Hz] (thesis: 3 Hz).
    amp_volts_per_volt : float
        Amplifier gain at 0 dB [V/V].
    start : {"rest", "steady"}
        Initial state of each realization: ``"rest"``, the equilibrium (the
        first ``transient_periods`` periods are discarded); ``"steady"``, the
        periodic steady state of the linearized rig for that realization's
        drive (:mod:`bench.vibration.steady_start`; one period discarded, the
        anti-alias filter's head). Not the default: it changes every result.
    """

    f_min: float = 2.0
    f_max: float = 100.0
    fs: float = 500.0
    decimation: int = 4
    period_s: float = 8.0
    n_periods: int = 3
    n_realizations: int = 4
    skip_tol: float = 1e-3
    rms_v: float = 0.1
    gain_db: float = -9.3
    amp_cutoff_hz: float = 3.0
    amp_volts_per_volt: float = 1.0
    start: str = "rest"

    def __post_init__(self) -> None:
        if self.start not in START:
            raise ValueError(f"Excitation.start: expected one of {START}, got {self.start!r}")

    def record(self) -> dict[str, Any]:
        """The settings as the JSON records store them (``start`` only when not at rest).

        Returns
        -------
        dict
            ``dataclasses.asdict`` of the settings; a test started at rest
            (the default) records no ``start``, as before the option existed.
        """
        out = asdict(self)
        if self.start == "rest":
            del out["start"]
        return out

    @property
    def period(self) -> int:
        """Samples per period at the analyser rate [-]."""
        return round(self.period_s * self.fs)

    @property
    def fs_sim(self) -> float:
        """Simulation sample rate ``fs * decimation`` [Hz]."""
        return self.fs * self.decimation


def amplifier_response(freq_hz: np.ndarray, exc: Excitation) -> np.ndarray:
    """Complex gain of the power amplifier: first-order high-pass at its cutoff, times the gain.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz].
    exc : Excitation
        Gives ``gain_db``, ``amp_cutoff_hz`` and ``amp_volts_per_volt``.

    Returns
    -------
    array, shape (n_freq,), complex
        Amplifier output per generator volt [V/V].
    """
    s = 1j * np.asarray(freq_hz, float)
    return exc.amp_volts_per_volt * 10 ** (exc.gain_db / 20) * s / (s + exc.amp_cutoff_hz)


@dataclass(frozen=True, eq=False)
class Rig:
    """A compiled model of robot, shaker and sensors at a test posture.

    Attributes
    ----------
    model : mujoco.MjModel
        Robot, shaker and sensors.
    qpos : array, shape (nq,)
        Static equilibrium (servos holding, gravity on) [rad] or [m].
    qvel : array, shape (nv,)
        Zero velocities.
    ctrl : array, shape (nu,)
        Controls at equilibrium (servo targets; shaker 0).
    shaker_index : int
        Index of the shaker actuator in ``ctrl``.
    force_row : int
        Row of the axial load-cell force in ``sensordata``.
    accelerometer : AccelerometerRows
        Rows of the accelerometer sites' positions and attitudes in
        ``sensordata`` (:mod:`bench.vibration.accelerometer`).
    force_sign : float
        Multiplies the sensor so that positive force pushes the structure
        along the shaker axis.
    accel_names : tuple of str
        ``"<site>.x"``, ``.y``, ``.z`` for each accelerometer row.
    push_point : array, shape (3,), optional
        Where the stinger meets the structure, world frame [m].
    push_direction : array, shape (3,), optional
        Unit vector of the shaker's push (from shaker to robot), world frame.
    orientation : str, optional
        Shaker orientation label (thesis A-F).
    mujoco_accel_rows : array of int, optional
        Rows of MuJoCo's ``accelerometer`` sensors at the same sites, in the
        order of ``accel_names``, when the rig has them (comparisons only).
    """

    model: mujoco.MjModel
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    shaker_index: int
    force_row: int
    accelerometer: AccelerometerRows
    force_sign: float
    accel_names: tuple[str, ...]
    push_point: np.ndarray | None = None
    push_direction: np.ndarray | None = None
    orientation: str = ""
    mujoco_accel_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


@dataclass(frozen=True, eq=False)
class ShakerRecording:
    """What one shaker test recorded and estimated (:func:`run_test`).

    Attributes
    ----------
    force : array, shape (n_realizations, n_samples)
        Load cell reading [N] at the analyser rate.
    accel : array, shape (n_realizations, n_outputs, n_samples)
        Accelerometer readings [m/s^2].
    fs : float
        Analyser sample rate [Hz].
    period : int
        Samples per period at the analyser rate.
    skip_periods : int
        Periods skipped per realization (transient).
    lines : array of int
        Excited DFT lines.
    frf : FRFEstimate
        Inertance [m/s^2/N] per accelerometer row.
    noise : NoiseDistortion
        Noise and nonlinear distortion of the robust method.
    exact : array, shape (n_outputs, n_lines), complex
        Exact inertance of the linearized model on the excited lines [m/s^2/N].
    sigma_min : float
        Slowest modal decay rate [1/s].
    accel_names : tuple of str
        ``"<site>.x"``, ``.y``, ``.z`` per accelerometer row.
    geometry : UFFGeometry or None
        Accelerometer sites and driving point of the rig
        (:func:`bench.vibration.rig.rig_geometry`), for the UFF files; None
        for a rig that does not record where the shaker pushes.
    """

    force: np.ndarray
    accel: np.ndarray
    fs: float
    period: int
    skip_periods: int
    lines: np.ndarray
    frf: FRFEstimate
    noise: NoiseDistortion
    exact: np.ndarray
    sigma_min: float
    accel_names: tuple[str, ...] = field(default=())
    geometry: UFFGeometry | None = None


def rollout_model(mj_model: mujoco.MjModel) -> mujoco.MjModel:
    """The model the rollout steps: collision detection off where no contact can occur.

    With no explicit contact pair and every geom's ``contype`` and
    ``conaffinity`` zero (the lab's rigs), ``mj_collision`` can find nothing,
    yet its broad phase runs every step (about 3 % of a step of the 21-dof
    rig). Switching it off (``mjDSBL_CONTACT``) leaves every state and sensor
    value of the rollout the same bit for bit (tests/test_steady_start.py,
    docs/speed.md "The main job"). Any other model is returned as it is.

    Parameters
    ----------
    mj_model : mujoco.MjModel

    Returns
    -------
    mujoco.MjModel
        A copy with ``mjDSBL_CONTACT`` set, or ``mj_model`` itself.
    """
    if (
        mj_model.npair
        or mj_model.nflex
        or np.any(mj_model.geom_contype)
        or np.any(mj_model.geom_conaffinity)
    ):
        return mj_model
    m = copy.copy(mj_model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return m


def _state(rig: Rig) -> np.ndarray:
    m = rig.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.ctrl[:] = rig.qpos, rig.qvel, rig.ctrl
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    return state


def run_test(
    rig: Rig,
    exc: Excitation,
    rng: np.random.Generator,
    *,
    force_sensor: Transducer = LOAD_CELL,
    accelerometer: Transducer = ACCELEROMETER,
    noise: bool = True,
    lin: LinearModel | None = None,
    progress: Callable[[str], None] | None = None,
) -> ShakerRecording:
    """Excite, simulate, acquire and estimate the inertance FRFs of one test.

    Parameters
    ----------
    rig : Rig
        The test set-up (:func:`bench.vibration.rig.build_rig`).
    exc : Excitation
        Excitation and analyser settings.
    rng : numpy.random.Generator
        Source of the multisine phases and of the acquisition noise.
    force_sensor : Transducer
        The load cell's channel.
    accelerometer : Transducer
        The accelerometers' channels.
    noise : bool
        ``False``: exact acquisition (no noise, hum or quantization).
    lin : LinearModel, optional
        The rig's linearization, if already computed (:func:`linear_model`).
    progress : callable, optional
        Called with a one-line message before the rollout.

    Returns
    -------
    ShakerRecording
        Readings, the estimated and the exact inertance FRFs.
    """
    lin = lin if lin is not None else linear_model(rig)
    sigma = slowest_decay(lin, exc.f_max)
    steady = exc.start == "steady"
    # from the periodic steady state only the anti-alias filter's head is discarded
    skip = 1 if steady else max(1, transient_periods(sigma, exc.period_s, exc.skip_tol))
    P_sim = exc.period * exc.decimation
    # one more period at the end: the anti-alias filter's tail must not reach the data
    n_per = skip + exc.n_periods + 1
    # the accelerometer's centred stencil needs pad steps before the first sample and
    # after the last: they are simulated (at rest before a rest start, the periodic
    # steady state before a steady start), never replaced by one-sided differences
    pad = rig.accelerometer.pad
    # the generator output, then the amplifier applied exactly on the periodic lines
    periods, lines = [], None
    for _ in range(exc.n_realizations):
        ms = multisine(
            rng, fs=exc.fs_sim, period=P_sim, f_min=exc.f_min, f_max=exc.f_max, rms=exc.rms_v
        )
        X = np.fft.rfft(ms.signal)
        f = np.fft.rfftfreq(P_sim, 1 / exc.fs_sim)
        periods.append(np.fft.irfft(X * amplifier_response(f, exc), n=P_sim))
        lines = ms.lines
    m = rig.model
    n_steps = n_per * P_sim
    ctrl = np.tile(rig.ctrl, (exc.n_realizations, pad + n_steps + pad, 1))
    drive = np.tile(np.array(periods), (1, n_per))
    ctrl[:, pad : pad + n_steps, rig.shaker_index] = drive
    ctrl[:, pad + n_steps :, rig.shaker_index] = drive[:, :pad]  # the periodic drive goes on
    if progress:
        progress(f"rollout: {exc.n_realizations} x {n_steps + 2 * pad} steps")
    if steady:
        # the drives are deviations from the equilibrium's shaker control; the rollout
        # starts pad steps before the first sample, at the periodic state of that phase
        drives = np.array(periods) - rig.ctrl[rig.shaker_index]
        ctrl[:, :pad, rig.shaker_index] = drive[:, n_steps - pad :]
        state0 = periodic_states(
            m, rig.qpos, rig.ctrl, lin, np.roll(drives, pad, axis=1), rig.shaker_index
        )
    else:
        # at rest at the equilibrium (shaker off) for pad steps before the first sample
        state0 = np.tile(_state(rig), (exc.n_realizations, 1))
    m_roll = rollout_model(m)
    data = [mujoco.MjData(m_roll)]
    c0 = time.process_time()
    states, sens_all = rollout.rollout(m_roll, data, state0, ctrl)
    _ROLLOUT_CPU_S[0] += time.process_time() - c0
    check_finite_state("shaker test rollout", states, sens_all)
    del states
    # row k of sensordata is computed from state k (before step k): the load cell's force,
    # the sites' positions and attitudes; the accelerometer's s_k is centred on row k too
    force = rig.force_sign * sens_all[:, pad : pad + n_steps, rig.force_row]
    accel_t = specific_force(sens_all, rig.accelerometer)  # (realization, sample, output)
    del sens_all
    if steady:
        # what the analyser reads: the force and the specific force
        last = skip + exc.n_periods - 1
        err = max(
            periodicity_error(force[:, :, None], P_sim, skip, last),
            periodicity_error(accel_t, P_sim, skip, last),
        )
        if not err < exc.skip_tol:
            raise RuntimeError(
                f"shaker test started at the steady state: the measured periods differ by "
                f"{err:.3g} of the response (skip_tol {exc.skip_tol:g}); the rig is not linear "
                f"enough for Excitation(start='steady'), use start='rest'"
            )
    # (realization, output, sample) as a view of the time-major specific force: acquire
    # keeps that layout, which the compiled FIR reads in place
    accel = np.transpose(accel_t, (0, 2, 1))
    f_meas = acquire(force, exc.fs_sim, force_sensor, rng, decimation=exc.decimation, noise=noise)
    a_meas = acquire(accel, exc.fs_sim, accelerometer, rng, decimation=exc.decimation, noise=noise)
    keep = (n_per - 1) * exc.period
    f_meas, a_meas = f_meas[..., :keep], a_meas[..., :keep]
    # the analyser's lines are the multisine's lines (same period in its own samples)
    frf, nd = estimate_frf_realizations(
        f_meas, a_meas, exc.fs, period=exc.period, skip_periods=skip, lines=lines
    )
    exact = exact_inertance(rig, lin, frf.freq_hz[lines])
    geometry = rig_geometry(rig) if rig.push_point is not None else None
    return ShakerRecording(
        f_meas,
        a_meas,
        exc.fs,
        exc.period,
        skip,
        lines,
        frf,
        nd,
        exact,
        sigma,
        rig.accel_names,
        geometry,
    )
