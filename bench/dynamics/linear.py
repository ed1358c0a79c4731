"""Linear models of a MuJoCo model at rest: discrete (``mjd_transitionFD``), continuous, FRFs.

:func:`linearize` wraps ``mujoco.mjd_transitionFD`` (the discrete model the
simulation steps, integrator included); :func:`mck` builds the continuous
``M q'' + C q' + K q = 0`` from the model's elastic elements
(:func:`elastic_elements`) and the gravity stiffness (:func:`bias_jacobians`);
:func:`exact_frf` evaluates ``C (zI - A)^-1 B + D`` through python-control
or a direct solve.

Integrator (measured, tests/test_dynamics.py): MuJoCo's Euler family treats
stiffness explicitly (raising a mode's discrete frequency by about
``(omega h)^2 / 24``) and ``implicitfast`` its damping implicitly (lowering it
by about ``zeta omega h``); one mode stepped alone predicts the difference
between the discrete and the continuous modes to 0.05 % of frequency. For the
twelve modes at 0.5 ms: frequencies within 0.15 %, damping ratios within 1.5 %.
The stiffest joints' modes (up to 450 Hz, the stiffness tuner's limit) stay below
the explicit-stiffness stability limit ``omega h < 2`` (637 Hz).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .elastic import ElasticElement, elastic_elements
from .spec import equilibrium_keyframe

__all__ = [
    "ElasticElement",
    "LinearModel",
    "bias_jacobians",
    "elastic_elements",
    "exact_frf",
    "frequency_states",
    "linearize",
    "mck",
]


def _sensor_rows(mj_model: mujoco.MjModel) -> list[tuple[str, np.ndarray]]:
    rows = []
    for s in range(mj_model.nsensor):
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, s) or f"sensor{s}"
        adr, dim = mj_model.sensor_adr[s], mj_model.sensor_dim[s]
        rows.append((name, np.arange(adr, adr + dim)))
    return rows


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Discrete-time linearization ``x+ = A x + B u``, ``y = C x + D u`` about a state.

    ``x = (dq, dqvel)`` with ``dq`` in the tangent space of ``qpos`` (hinge and
    slide coordinates themselves), ``u`` the actuator controls, ``y`` the
    selected sensor rows.

    Attributes
    ----------
    A : array, shape (2 nv, 2 nv)
        State transition over one timestep [-, s, 1/s].
    B : array, shape (2 nv, nu)
        Input matrix [state unit per control unit].
    C : array, shape (ny, 2 nv)
        Output matrix [sensor unit per state unit].
    D : array, shape (ny, nu)
        Feedthrough [sensor unit per control unit].
    dt : float
        Timestep [s].
    qpos : array, shape (nq,)
        The positions linearized about [rad] or [m].
    ctrl : array, shape (nu,)
        The controls linearized about.
    output_names : tuple of str
        ``"<sensor>.<x|y|z>"`` (or ``"<sensor>[k]"``) per row of ``C``.
    input_names : tuple of str
        Actuator names per column of ``B``.
    mj_model : mujoco.MjModel
        The model (for mode energies and site shapes).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    qpos: np.ndarray
    ctrl: np.ndarray
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    mj_model: mujoco.MjModel = field(repr=False)

    def poles_continuous(self) -> np.ndarray:
        """Continuous-time equivalents of the eigenvalues of ``A``.

        Returns
        -------
        array, shape (n_poles,), complex
            ``log(z) / dt`` for every eigenvalue ``z`` with ``|z| > 1e-300`` [1/s].
        """
        z = np.linalg.eigvals(self.A).astype(complex)
        return np.log(z[np.abs(z) > 1e-300]) / self.dt

    def input_index(self, name: str) -> int:
        """Column of ``B`` of the actuator ``name``.

        Parameters
        ----------
        name : str
            Actuator name.

        Returns
        -------
        int
        """
        return self.input_names.index(name)

    def output_indices(self, names: Sequence[str]) -> np.ndarray:
        """Rows of ``C`` of the outputs ``names``.

        Parameters
        ----------
        names : sequence of str
            Output names (:attr:`output_names`).

        Returns
        -------
        array of int, shape (len(names),)
        """
        return np.array([self.output_names.index(n) for n in names], dtype=int)


def linearize(
    mj_model: mujoco.MjModel,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    *,
    sensors: Sequence[str] | None = None,
    eps: float = 1e-6,
    centered: bool = True,
) -> LinearModel:
    """``mujoco.mjd_transitionFD`` about a state at rest.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        Any integrator but RK4 (``mjd_transitionFD`` refuses it); no actuator
        activations.
    qpos : array, shape (nq,), optional
        Positions [rad] or [m]; default: the keyframe ``"equilibrium"`` of
        :func:`bench.dynamics.spec.dynamic_spec`.
    ctrl : array, shape (nu,), optional
        Controls; default: that keyframe's.
    sensors : sequence of str, optional
        Names of the sensors whose rows make ``C`` and ``D``; default all.
    eps : float
        Finite-difference step (state tangent space and controls).
    centered : bool
        Centered differences.

    Returns
    -------
    LinearModel
        ``A``, ``B`` of the full state, ``C``, ``D`` of the chosen sensors.

    Notes
    -----
    docs/facts.md: ``C`` has shape (nsensordata, 2 nv + na) and ``D`` (nsensordata,
    nu) (the docstring of ``mjd_transitionFD`` swaps them).
    """
    if int(mj_model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        raise ValueError("mjd_transitionFD does not support the RK4 integrator")
    if mj_model.na:
        raise ValueError("models with actuator activations are not supported here")
    if qpos is None or ctrl is None:
        kq, kc = equilibrium_keyframe(mj_model)
        qpos = kq if qpos is None else qpos
        ctrl = kc if ctrl is None else ctrl
    qpos = np.asarray(qpos, dtype=float)
    ctrl = np.asarray(ctrl, dtype=float)
    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
    mujoco.mj_forward(mj_model, d)
    nx = 2 * mj_model.nv
    A = np.zeros((nx, nx))
    B = np.zeros((nx, mj_model.nu))
    C = np.zeros((mj_model.nsensordata, nx))
    D = np.zeros((mj_model.nsensordata, mj_model.nu))
    mujoco.mjd_transitionFD(mj_model, d, eps, centered, A, B, C, D)
    rows: list[int] = []
    names: list[str] = []
    wanted = None if sensors is None else list(sensors)
    available = _sensor_rows(mj_model)
    if wanted is not None:
        missing = sorted(set(wanted) - {n for n, _ in available})
        if missing:
            raise ValueError(f"model has no sensor named {missing}")
        available = sorted(
            (x for x in available if x[0] in wanted), key=lambda x: wanted.index(x[0])
        )
    for name, idx in available:
        rows.extend(idx)
        labels = "xyz" if len(idx) == 3 else [f"[{k}]" for k in range(len(idx))]
        names.extend(f"{name}.{c}" if len(idx) == 3 else f"{name}{c}" for c in labels)
    out = np.array(rows, dtype=int)
    inputs = tuple(
        mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator{a}"
        for a in range(mj_model.nu)
    )
    return LinearModel(
        A,
        B,
        C[out],
        D[out],
        float(mj_model.opt.timestep),
        qpos.copy(),
        ctrl.copy(),
        tuple(names),
        inputs,
        mj_model,
    )


# -- continuous model -----------------------------------------------------------------------------


def _perturbed(mj_model, d, qpos, k, h):
    v = np.zeros(mj_model.nv)
    v[k] = h
    q = qpos.copy()
    mujoco.mj_integratePos(mj_model, q, v, 1.0)
    d.qpos[:] = q


def bias_jacobians(
    mj_model: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray, eps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Centered differences of ``qfrc_bias`` in ``q`` and ``qvel`` at rest.

    Parameters
    ----------
    mj_model : mujoco.MjModel
    qpos : array, shape (nq,)
        Positions about which to differentiate [rad] or [m].
    ctrl : array, shape (nu,)
        Controls.
    eps : float
        Step in the tangent space of ``qpos`` and in ``qvel``.

    Returns
    -------
    Kb : array, shape (nv, nv)
        ``d qfrc_bias / dq``: the gravity (geometric) stiffness [N m/rad] or [N/m].
    Cb : array, shape (nv, nv)
        ``d qfrc_bias / dqvel`` at rest [N m s/rad] or [N s/m].
    """
    nv = mj_model.nv
    d = mujoco.MjData(mj_model)
    d.ctrl[:] = ctrl
    Kb = np.zeros((nv, nv))
    Cb = np.zeros((nv, nv))
    for k in range(nv):
        cols = []
        for h in (eps, -eps):
            _perturbed(mj_model, d, qpos, k, h)
            d.qvel[:] = 0.0
            mujoco.mj_forward(mj_model, d)
            cols.append(d.qfrc_bias.copy())
        Kb[:, k] = (cols[0] - cols[1]) / (2 * eps)
        cols = []
        for h in (eps, -eps):
            d.qpos[:] = qpos
            d.qvel[:] = 0.0
            d.qvel[k] = h
            mujoco.mj_forward(mj_model, d)
            cols.append(d.qfrc_bias.copy())
        Cb[:, k] = (cols[0] - cols[1]) / (2 * eps)
    return Kb, Cb


def mck(
    mj_model: mujoco.MjModel,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    *,
    eps: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time ``M q'' + C q' + K q = B u`` about a state at rest.

    ``M`` from ``mj_fullM``; ``K`` and ``C`` from the model: joint springs and
    dampers, servo gains (``-biasprm[1:3]`` of joint-transmission actuators,
    times gear squared), tendon springs (``k J^T J``), plus the gravity
    (geometric) stiffness ``d qfrc_bias / dq`` by centered differences.

    Parameters
    ----------
    mj_model : mujoco.MjModel
    qpos : array, shape (nq,), optional
        Positions [rad] or [m]; default the keyframe ``"equilibrium"``.
    ctrl : array, shape (nu,), optional
        Controls; default that keyframe's.
    eps : float
        Finite-difference step of the gravity stiffness.

    Returns
    -------
    M, C, K : arrays, shape (nv, nv)
        [kg, kg m^2 ...], [N s/m ...], [N/m, N m/rad ...] in generalized coordinates.
    """
    if qpos is None or ctrl is None:
        kq, kc = equilibrium_keyframe(mj_model)
        qpos = kq if qpos is None else qpos
        ctrl = kc if ctrl is None else ctrl
    qpos = np.asarray(qpos, dtype=float)
    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    K = np.zeros_like(M)
    C = np.zeros_like(M)
    for _, _, row, k, c in elastic_elements(mj_model, d):
        K += k * np.outer(row, row)
        C += c * np.outer(row, row)
    Kb, Cb = bias_jacobians(mj_model, qpos, ctrl, eps)
    return M, C + Cb, K + Kb


# -- FRFs -----------------------------------------------------------------------------------------


def frequency_states(lin: LinearModel, freq_hz: np.ndarray, input_index: int) -> np.ndarray:
    """State response to a unit input, ``(zI - A)^-1 B[:, input]`` at ``z = exp(j 2 pi f dt)``.

    One batched LAPACK call for all frequencies (blocks of :data:`_SOLVE_BLOCK`),
    each system solved exactly as a separate ``np.linalg.solve(z I - A, b)``
    solves it, bit for bit.

    Parameters
    ----------
    lin : LinearModel
        The discrete model (:func:`linearize`).
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz].
    input_index : int
        Column of ``B`` (actuator).

    Returns
    -------
    array, shape (n_freq, n_states), complex
        State per input unit, one row per frequency.
    """
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    n = lin.A.shape[0]
    b = np.ascontiguousarray(lin.B[:, input_index])
    eye = np.eye(n)
    X = np.empty((len(f), n), dtype=complex)
    for k0 in range(0, len(f), _SOLVE_BLOCK):
        z = np.exp(2j * np.pi * f[k0 : k0 + _SOLVE_BLOCK] * lin.dt)
        M = z[:, None, None] * eye - lin.A
        X[k0 : k0 + len(z)] = np.linalg.solve(M, np.broadcast_to(b[:, None], (len(z), n, 1)))[
            ..., 0
        ]
    return X


#: frequencies per batched solve (bounds the memory of the stacked matrices)
_SOLVE_BLOCK = 256


def exact_frf(
    lin: LinearModel,
    freq_hz: np.ndarray,
    input_index: int,
    output_indices: Sequence[int] | np.ndarray,
    *,
    method: str = "control",
) -> np.ndarray:
    """Exact FRF of the discrete linear model, ``C (zI - A)^-1 B + D`` at ``z = exp(j 2 pi f dt)``.

    Parameters
    ----------
    lin : LinearModel
        The discrete model (:func:`linearize`).
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz] (any order), below the Nyquist frequency ``1 / (2 dt)``.
    input_index : int
        Column of ``B`` (actuator).
    output_indices : sequence or array of int
        Rows of ``C``.
    method : {"control", "direct"}
        python-control (``control.ss`` and ``control.frequency_response``) or
        one linear solve per frequency (:func:`frequency_states`).

    Returns
    -------
    array, shape (len(output_indices), n_freq), complex
        Output units per input unit (e.g. m/N for a position sensor and a force input).
    """
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    rows = np.asarray(output_indices, dtype=int)
    B = lin.B[:, [input_index]]
    C = lin.C[rows]
    D = lin.D[rows][:, [input_index]]
    if method == "control":
        import control  # lazily: only FRFs need python-control

        order = np.argsort(f)  # frequency_response sorts its frequencies
        sys = control.ss(lin.A, B, C, D, lin.dt)
        resp = control.frequency_response(sys, 2 * np.pi * f[order], squeeze=False)
        H = np.empty((len(rows), len(f)), dtype=complex)
        H[:, order] = np.asarray(resp.complex)[:, 0, :]
        return H
    if method != "direct":
        raise ValueError(f"method: expected 'control' or 'direct', got {method!r}")
    X = frequency_states(lin, f, input_index)
    H = np.empty((len(rows), len(f)), dtype=complex)
    for k in range(len(f)):
        H[:, k] = C @ X[k] + D[:, 0]
    return H
