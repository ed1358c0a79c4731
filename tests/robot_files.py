"""Helpers for the robot-file tests: fixtures, and MuJoCo's own URDF compiler as reference."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from calib.kinematics.model import RobotModel

FIXTURES = Path(__file__).parent / "fixtures" / "robots"
_DROP = ("visual", "collision", "gazebo", "transmission", "inertial")
_COMPILER = (
    '<mujoco><compiler fusestatic="false" discardvisual="true" boundmass="0.001" '
    'boundinertia="1e-6" angle="radian"/></mujoco>'
)


def mujoco_from_urdf(text: str) -> mujoco.MjModel:
    """MuJoCo's own URDF compiler on ``text``, meshes and plug-ins removed, fixed links kept."""
    root = ET.fromstring(text)
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag in _DROP:
                parent.remove(child)
    xml = ET.tostring(root, encoding="unicode")
    xml = re.sub(r"(<robot[^>]*>)", r"\1" + _COMPILER, xml, count=1)
    return mujoco.MjModel.from_xml_string(xml)


def mujoco_points(
    mj: mujoco.MjModel, joints, q: np.ndarray, frames: list[tuple[str, np.ndarray]], kind="body"
) -> np.ndarray:
    """World positions of points fixed in bodies (or sites), by ``mj_kinematics``, (N, m, 3)."""
    data = mujoco.MjData(mj)
    adr = [mj.joint(name).qposadr[0] for name in joints]
    out = np.empty((len(q), len(frames), 3))
    for r, row in enumerate(np.atleast_2d(q)):
        data.qpos[:] = mj.qpos0
        data.qpos[adr] = row
        mujoco.mj_kinematics(mj, data)
        for c, (name, xyz) in enumerate(frames):
            obj = data.body(name) if kind == "body" else data.site(name)
            out[r, c] = obj.xmat.reshape(3, 3) @ xyz + obj.xpos
    return out


def random_joint_positions(model: RobotModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint positions within the file's limits (+/- pi rad or +/- 0.5 m where unlimited)."""
    assert model.chain is not None
    lo, hi = model.chain.lower.copy(), model.chain.upper.copy()
    span = np.array([math.pi if j == "R" else 0.5 for j in model.joints])
    lo = np.where(np.isfinite(lo), lo, -span)
    hi = np.where(np.isfinite(hi), hi, span)
    return rng.uniform(lo, hi, (n, model.n_joints))
