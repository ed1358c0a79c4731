"""Where a shaker test's nodes are, for the UFF files: accelerometer sites and the driving point.

Re-exported by :mod:`bench.vibration.shaker_test`, whose :class:`Rig` it reads.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from calib.frf.uff_geometry import UFFGeometry

if TYPE_CHECKING:
    from bench.vibration.shaker_test import Rig

__all__ = ["REFERENCE_NODE", "rig_geometry"]

#: node of the driving point in the UFF files (the sites are nodes 1 .. n)
REFERENCE_NODE = 1000


def rig_geometry(rig: Rig) -> UFFGeometry:
    """Nodes of a shaker test for the UFF files: accelerometer sites and the driving point.

    Parameters
    ----------
    rig : Rig
        The test set-up at its equilibrium, with ``push_point`` and
        ``push_direction`` (:func:`bench.vibration.rig.build_rig` sets them).

    Returns
    -------
    UFFGeometry
        Nodes 1 .. n at the accelerometer sites in the order of
        ``rig.accel_names`` (frames: the sites', in which the accelerometer
        axes x, y, z are read), then :data:`REFERENCE_NODE` where the stinger
        meets the structure, its x axis along the push (from shaker to robot),
        world coordinates [m].
    """
    if rig.push_point is None or rig.push_direction is None:
        raise ValueError("rig_geometry: the rig does not record where the shaker pushes")
    d = mujoco.MjData(rig.model)
    d.qpos[:] = rig.qpos
    mujoco.mj_kinematics(rig.model, d)
    sites = list(dict.fromkeys(n.split(".")[0] for n in rig.accel_names))
    xyz, frames = [], []
    for name in sites:
        sid = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_SITE, name)
        xyz.append(d.site_xpos[sid].copy())
        frames.append(d.site_xmat[sid].reshape(3, 3).copy())
    u = np.asarray(rig.push_direction, float)
    # complete x = u to a right-handed frame, y horizontal where possible
    y = np.cross([0.0, 0.0, 1.0], u)
    y = y / np.linalg.norm(y) if np.linalg.norm(y) > 1e-9 else np.array([0.0, 1.0, 0.0])
    xyz.append(np.asarray(rig.push_point, float))
    frames.append(np.column_stack([u, y, np.cross(u, y)]))
    label = f"driving point {rig.orientation}".rstrip()
    return UFFGeometry(
        node_ids=np.r_[np.arange(1, len(sites) + 1), REFERENCE_NODE],
        coordinates=np.array(xyz),
        frames=np.array(frames),
        names=(*sites, label),
    )
