"""Writing a calibrated robot to an MJCF file MuJoCo loads, in full precision.

:func:`write_mjcf` compiles the model's chain (:func:`bench.robot.mjcf.build_spec`),
saves it with ``to_xml`` and rewrites the chain's kinematic attributes with every
digit (MuJoCo's writer rounds them), atomically.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from calib.io.atomic import atomic_write_text
from calib.kinematics.model import RobotModel

from .mjcf import _joint_name, _slot_body_name, build_spec

__all__ = ["write_mjcf"]


def _full_precision(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _restore_precision(xml: str, mj_model: mujoco.MjModel, model: RobotModel) -> str:
    """Rewrite the chain's kinematic attributes of ``to_xml`` output in full precision.

    ``MjSpec.to_xml`` prints 6 significant digits (about 0.1 um at 0.4 m, a
    few urad in the quaternions): too coarse for a calibrated robot. The body
    frames, chain joint ranges and model sites are set from the compiled
    model with round-trip exact decimal representations.
    """
    n = model.n_joints
    bodies = {_slot_body_name(i, n) for i in range(1, n + 2)} | {"base"}
    joints = {_joint_name(i) for i in range(1, n + 1)}
    sites = {s.name for s in model.sites}
    root = ET.fromstring(xml)
    for el in root.iter("body"):
        name = el.get("name")
        if name not in bodies:
            continue
        bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
        for attr in ("euler", "axisangle", "xyaxes", "zaxis"):
            el.attrib.pop(attr, None)
        el.set("pos", _full_precision(mj_model.body_pos[bid]))
        el.set("quat", _full_precision(mj_model.body_quat[bid]))
    for el in root.iter("joint"):
        name = el.get("name")
        if name in joints and "range" in el.attrib:
            jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
            el.set("range", _full_precision(mj_model.jnt_range[jid]))
    for el in root.iter("site"):
        name = el.get("name")
        if name in sites:
            sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, name)
            el.set("pos", _full_precision(mj_model.site_pos[sid]))
    for el in root.iter("light"):
        # MuJoCo >= 3.3.3 writes type="directional"; 3.3.0-3.3.2 know only directional="true"
        kind = el.attrib.pop("type", None)
        if kind == "directional":
            el.set("directional", "true")
        elif kind not in (None, "spot"):
            raise ValueError(f"light {el.get('name')!r}: type {kind!r} has no MuJoCo 3.3.0 form")
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def write_mjcf(
    model: RobotModel, path: str | os.PathLike, *, spec: mujoco.MjSpec | None = None
) -> Path:
    """Write the robot of ``model`` as an MJCF file, atomically.

    The file is the spec of :func:`build_spec` (``spec`` defaults as there)
    saved by ``MjSpec.to_xml``, with the chain's body frames, joint ranges and
    site positions in full precision, so that loading it reproduces the
    model's kinematics to rounding, and lights in the form MuJoCo 3.3.0 reads
    (``directional="true"``, not ``type``). Written with :func:`calib.io.atomic_write_text`
    (temporary file in the same folder, then renamed over ``path``; a new
    file gets the permissions of a normal file, ``0o666`` minus the umask).

    Parameters
    ----------
    model : RobotModel
        The robot (SI values).
    path : str or path-like
        The MJCF file to write.
    spec : mujoco.MjSpec, optional
        Base spec as for :func:`build_spec`.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    spec = build_spec(model, spec=spec)
    mj_model = spec.compile()
    xml = _restore_precision(spec.to_xml(), mj_model, model)
    atomic_write_text(path, xml)
    return path
