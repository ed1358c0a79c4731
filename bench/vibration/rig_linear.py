"""The shaker rig's linear model: linearization, exact inertance, slowest decay.

The rig (:class:`bench.vibration.shaker_test.Rig`) linearized at its
equilibrium (:func:`bench.dynamics.linearize`, the discrete model MuJoCo
steps) gives the exact FRF of every measurement of a shaker test
(:func:`exact_inertance`) and the decay rate that sets how many periods a
test skips (:func:`slowest_decay`, docs/facts.md). Re-exported by
:mod:`bench.vibration.shaker_test`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from bench.dynamics import LinearModel, frequency_states, linearize
from bench.vibration.accelerometer import specific_force_frf

if TYPE_CHECKING:
    from bench.vibration.shaker_test import Rig

__all__ = ["exact_inertance", "linear_model", "rest_sensordata", "slowest_decay"]


def linear_model(rig: Rig, eps: float = 1e-6) -> LinearModel:
    """The rig linearized at its equilibrium (:func:`bench.dynamics.linearize`), all sensors.

    Parameters
    ----------
    rig : Rig
        The test set-up.
    eps : float
        Finite-difference step of ``mjd_transitionFD``.

    Returns
    -------
    LinearModel
        Discrete model at the rig's timestep, every sensor row an output.
    """
    return linearize(rig.model, rig.qpos, rig.ctrl, eps=eps)


def rest_sensordata(rig: Rig) -> np.ndarray:
    """The rig's sensor values at its equilibrium, shape (nsensordata,)."""
    d = mujoco.MjData(rig.model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = rig.qpos, rig.qvel, rig.ctrl
    mujoco.mj_forward(rig.model, d)
    return d.sensordata.copy()


def exact_inertance(rig: Rig, lin: LinearModel, freq_hz: np.ndarray) -> np.ndarray:
    """Exact accelerometer/load-cell FRFs of the linearized rig (same input).

    The accelerometer rows are the exact linear response of the lab's
    accelerometer (:func:`bench.vibration.accelerometer.specific_force_frf`:
    the stencil's discrete response times the sites' position FRFs, rotated
    into the site frames, plus the gravity tilt of their attitudes).

    Parameters
    ----------
    rig : Rig
        The test set-up.
    lin : LinearModel
        Its linearization (:func:`linear_model`).
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz].

    Returns
    -------
    array, shape (n_accel_rows, n_freq), complex
        Inertance of each accelerometer row against the load cell's force [m/s^2/N].
    """
    # one state solve for both (what exact_frf "direct" computes per row set)
    X = frequency_states(lin, freq_hz, rig.shaker_index)
    acc = rig.accelerometer
    q0 = rest_sensordata(rig)[acc.quat_rows]
    if lin.C.shape[0] != rig.model.nsensordata:
        raise ValueError("exact_inertance: the linearization must keep every sensor row")
    Ha = specific_force_frf(acc, lin.C, lin.D[:, rig.shaker_index], X, freq_hz, q0)
    Hf = X @ lin.C[rig.force_row] + lin.D[rig.force_row, rig.shaker_index]
    return Ha / (rig.force_sign * Hf)


def slowest_decay(lin: LinearModel, f_max: float) -> float:
    """The slowest modal decay rate ``min(zeta omega)`` below ``2 f_max``.

    Parameters
    ----------
    lin : LinearModel
        The linearized rig.
    f_max : float
        Top of the excited band [Hz].

    Returns
    -------
    float
        ``min(-Re s)`` over the oscillatory poles between 0.5 Hz and ``2 f_max``
        (all poles if there are none) [1/s].
    """
    p = lin.poles_continuous()
    osc = p[(p.imag > 2 * np.pi * 0.5) & (p.imag < 2 * np.pi * 2 * f_max)]
    return float(np.min(-osc.real)) if osc.size else float(np.min(-p.real))
