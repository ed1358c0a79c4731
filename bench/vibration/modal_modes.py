"""The modal test's two computations of modes: the truth and the identification.

:func:`model_modes` is the eigen-analysis of the structure beyond the load cell
at the modal posture (the truth, never seen by the identification);
:func:`identify_modes` the poly-reference LSCF/LSFD of the measured inertances
(:func:`calib.modal.extract_modes`). Re-exported by
:mod:`bench.vibration.modal_test`.
"""

from __future__ import annotations

import numpy as np

from bench.dynamics import linearize, modal_posture, modes
from bench.vibration.rig import MODAL_LOCATIONS, structure_model
from calib.kinematics.model import RobotModel
from calib.modal import ModalExtraction, extract_modes

__all__ = ["MAX_ORDER", "identify_modes", "model_modes"]

#: highest LSCF order of the modal test's identification
MAX_ORDER = 80


def model_modes(model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The truth: modes of the structure beyond the load cell at the modal posture.

    Parameters
    ----------
    model : RobotModel
        The robot (true geometry).

    Returns
    -------
    freq_hz, damping_ratio : arrays, shape (n_modes,)
        Eigenvalues of the linearized structure [Hz], [-], ascending.
    shapes : array, shape (60, n_modes)
        Mode shapes at the 20 locations, each in its accelerometer's frame
        (rows ``<location>.x, .y, .z`` in :data:`MODAL_LOCATIONS` order).
    """
    import mujoco

    sm, sq, sc = structure_model(model, modal_posture(), accelerometers=MODAL_LOCATIONS)
    md = modes(linearize(sm, sq, sc), sites=tuple(MODAL_LOCATIONS))
    d = mujoco.MjData(sm)
    d.qpos[:] = sq
    mujoco.mj_kinematics(sm, d)
    rows = []
    for k, name in enumerate(MODAL_LOCATIONS):
        sid = mujoco.mj_name2id(sm, mujoco.mjtObj.mjOBJ_SITE, name)
        R = d.site_xmat[sid].reshape(3, 3)
        rows.append(R.T @ md.site_shapes[k])
    return md.freq_hz, md.damping_ratio, np.concatenate(rows, axis=0)


def identify_modes(
    freq_hz: np.ndarray,
    H: np.ndarray,
    *,
    f_min: float = 5.0,
    f_max: float = 100.0,
    max_order: int = MAX_ORDER,
) -> ModalExtraction:
    """The modal test's identification: poly-reference LSCF/LSFD on inertances, no truth.

    :func:`calib.modal.extract_modes` with the pole refinement on.

    Parameters
    ----------
    freq_hz : array, shape (n_lines,)
        Excited lines [Hz].
    H : complex array, shape (n_outputs, n_refs, n_lines)
        Inertances [(m/s^2)/N], one reference per test.
    f_min, f_max : float
        Band [Hz].
    max_order : int
        Highest LSCF order.

    Returns
    -------
    ModalExtraction
    """
    return extract_modes(
        freq_hz,
        H,
        f_min=f_min,
        f_max=f_max,
        max_order=max_order,
        frf_form="inertance",
        refine=True,
    )
