"""Start a shaker test at its periodic steady state instead of at rest (an option).

A test started at rest must discard ``transient_periods`` periods (5 of the 9
a realization simulates at the default settings) before the response is
periodic to the excitation's ``skip_tol``. A linear system driven by a
periodic input ``u`` of ``P`` steps has one periodic response; its state at the
start of a period is, on the DFT lines ``l`` of the period
(``z_l = exp(j 2 pi l / P)``),

    x_0 = (1 / P) sum_l (z_l I - A)^-1 B U_l,      U = fft(u),

the sum over the two-sided spectrum (``U_{P-l} = conj(U_l)``, so twice the
real part over ``0 < l < P / 2``). :func:`periodic_states` evaluates it with
the rig's discrete linearization (:func:`bench.dynamics.linearize`, the
integrator's own ``A`` and ``B``) and turns it into MuJoCo's full physics
state about the equilibrium. A rollout started there is periodic from its
first step up to the model's nonlinearity and the linearization's finite
differences (measured in docs/speed.md, "The main job"), so one period is
skipped (the anti-alias filter's head), not ``transient_periods``.

:func:`periodicity_error` is the check :func:`bench.vibration.shaker_test.run_test`
makes of every such rollout (the noise-free sensor data of the first
measured period against the last).
"""

from __future__ import annotations

import mujoco
import numpy as np

from bench.dynamics import LinearModel, frequency_states

__all__ = ["periodic_states", "periodicity_error", "steady_state_deviation"]


def steady_state_deviation(
    lin: LinearModel, drives: np.ndarray, input_index: int, *, rel_tol: float = 1e-13
) -> np.ndarray:
    """The periodic steady state of ``x+ = A x + B u`` at the start of a period.

    Parameters
    ----------
    lin : LinearModel
        The discrete model (state ``x = (dq, dqvel)`` about its equilibrium).
    drives : array, shape (n_signals, P)
        One period of the deviation of input ``input_index`` from its
        equilibrium value, per signal (the input during step ``k`` is
        ``drives[:, k]``) [control unit].
    input_index : int
        Column of ``B``.
    rel_tol : float
        DFT lines whose amplitude is below ``rel_tol`` times the largest of
        that signal contribute nothing measurable and are not solved for
        (a multisine excites only its band).

    Returns
    -------
    array, shape (n_signals, 2 nv)
        ``x_0`` per signal [tangent state units].
    """
    drives = np.atleast_2d(np.asarray(drives, dtype=float))
    P = drives.shape[1]
    U = np.fft.rfft(drives, axis=1)
    # the two-sided sum: DC and (even P) the Nyquist line once, the others twice
    weight = np.full(U.shape[1], 2.0)
    weight[0] = 1.0
    if P % 2 == 0:
        weight[-1] = 1.0
    mag = np.abs(U)
    used = np.flatnonzero((mag > rel_tol * mag.max(axis=1, keepdims=True)).any(axis=0))
    if used.size == 0:
        return np.zeros((drives.shape[0], lin.A.shape[0]))
    X = frequency_states(lin, used / (P * lin.dt), input_index)  # (n_used, nx)
    return np.real((U[:, used] * weight[used]) @ X) / P


def periodic_states(
    mj_model: mujoco.MjModel,
    qpos: np.ndarray,
    ctrl: np.ndarray,
    lin: LinearModel,
    drives: np.ndarray,
    input_index: int,
) -> np.ndarray:
    """MuJoCo full physics states at the periodic steady state of each drive.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        The rig (the model ``lin`` linearizes).
    qpos : array, shape (nq,)
        The equilibrium [rad] or [m].
    ctrl : array, shape (nu,)
        Controls at equilibrium (the drives are deviations from them).
    lin : LinearModel
        The rig's linearization at ``qpos``, ``ctrl``.
    drives : array, shape (n_signals, P)
        One period of the drive of actuator ``input_index`` per signal.
    input_index : int
        The driven actuator.

    Returns
    -------
    array, shape (n_signals, mj_stateSize(mjSTATE_FULLPHYSICS))
        Initial states for ``mujoco.rollout`` (positions ``qpos + dq``
        integrated on the joints' manifold, velocities ``dqvel``).
    """
    dx = steady_state_deviation(lin, drives, input_index)
    nv = mj_model.nv
    d = mujoco.MjData(mj_model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    out = np.empty((dx.shape[0], mujoco.mj_stateSize(mj_model, spec)))
    for i, x in enumerate(dx):
        q = np.array(qpos, dtype=float)
        mujoco.mj_integratePos(mj_model, q, x[:nv], 1.0)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, x[nv : 2 * nv], ctrl
        mujoco.mj_forward(mj_model, d)
        mujoco.mj_getState(mj_model, d, out[i], spec)
    return out


def periodicity_error(sens: np.ndarray, period: int, first: int, last: int) -> float:
    """How far a response is from periodic: period ``first`` against period ``last``.

    Parameters
    ----------
    sens : array, shape (n_realizations, n_steps, n_rows)
        Sensor data of a rollout (each row's static part cancels).
    period : int
        Steps per period.
    first, last : int
        Periods compared (0-based).

    Returns
    -------
    float
        ``max |y_first - y_last| / max |y_last - mean(y_last)|`` over samples,
        per sensor row, the largest over rows and realizations [-].
    """
    a = sens[:, first * period : (first + 1) * period]
    b = sens[:, last * period : (last + 1) * period]
    scale = np.max(np.abs(b - b.mean(axis=1, keepdims=True)), axis=1)
    diff = np.max(np.abs(a - b), axis=1)
    return float(np.max(diff / np.maximum(scale, 1e-300)))
