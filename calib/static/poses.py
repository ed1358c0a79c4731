"""Poses from three or more measured points (thesis section 2.3.1).

"An alternative [to measuring attitude] is to measure the positions of three
(or more) non-collinear sites on the manipulator's end effector. This
multiple-point position data may then be either converted immediately to
Euler-angle form or input directly to the calibration algorithm." The
thesis' Table 2.2 did the former: six pose quantities per posture. This
module does the conversion: the least-squares rigid fit of the sites' known
coordinates to their measured positions (Kabsch/Horn) gives the pose of the
link frame that carries them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from calib.kinematics.model import RobotModel, Site
from calib.kinematics.transforms import euler_zyx_from_matrix
from calib.static.measurements import MeasurementSet

__all__ = ["fit_pose", "points_to_poses"]


def fit_pose(p_local: np.ndarray, p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid transform ``R, t`` minimizing ``sum |R p_local + t - p_world|^2``.

    Parameters
    ----------
    p_local : array, shape (k, 3)
        Points in the link frame, ``k >= 3``, not collinear [m].
    p_world : array, shape (k, 3)
        The same points measured in the world frame [m].

    Returns
    -------
    R : array, shape (3, 3)
    t : array, shape (3,)
    """
    a, b = np.asarray(p_local, float), np.asarray(p_world, float)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    H = (a - ca).T @ (b - cb)
    s = np.linalg.svd(a - ca, compute_uv=False)
    if len(a) < 3 or s[1] <= 1e-9 * max(s[0], 1e-300):
        raise ValueError("fit_pose: needs three or more points that are not collinear")
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - R @ ca


def points_to_poses(
    model: RobotModel, data: MeasurementSet, *, link: int | None = None, frame_site: str = ""
) -> tuple[RobotModel, MeasurementSet]:
    """Replace the points of each posture by the pose of the link that carries them.

    Parameters
    ----------
    model : RobotModel
        The model whose sites were measured.
    data : MeasurementSet
        Position measurements of three or more sites on ``link`` per posture.
    link : int, optional
        Slot whose sites are converted (default: the end effector, ``n + 1``).
    frame_site : str
        Name of the site added at the frame origin (default ``"frame<link>"``).

    Returns
    -------
    model : RobotModel
        ``model`` with a site at the origin of the link frame.
    poses : MeasurementSet
        One point per posture: that site's position and the frame's ZYX
        attitude, fitted to the measured sites.
    """
    link = model.n_joints + 1 if link is None else link
    name = frame_site or f"frame{link}"
    on_link = {s.name: s for s in model.sites if s.link == link}
    labels, index, readings = data.postures()
    pos, att, w, lines = [], [], [], []
    for q, label in enumerate(labels):
        pts = [
            i
            for i in np.flatnonzero(index == q)
            if data.site[i] in on_link and data.has_position[i]
        ]
        if len(pts) < 3:
            raise ValueError(
                f"{data.source}: posture {label} has {len(pts)} measured sites on "
                f"slot {link}; three or more are needed for a pose"
            )
        local = np.array([on_link[data.site[i]].xyz for i in pts])
        try:
            R, t = fit_pose(local, data.position[pts])
        except ValueError as e:
            raise ValueError(f"{data.source}: posture {label}: {e}") from None
        pos.append(t)
        att.append(euler_zyx_from_matrix(R))
        w.append(np.mean(data.weight[pts]))
        lines.append(int(data.lines[pts[0]]))
    frame = Site(name, link, np.zeros(3))
    model2 = replace(model, sites=(*model.sites, frame))
    poses = MeasurementSet(
        tuple(labels),
        (name,) * len(labels),
        readings,
        np.array(pos),
        np.array(att),
        weight=np.array(w),
        source=data.source,
        lines=np.array(lines),
    )
    return model2, poses
