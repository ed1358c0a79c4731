"""An electrodynamic shaker with stinger and load cell, and accelerometer sites, in MjSpec.

The shaker is modelled physically (thesis 3.3.4.1, Figure 3.2) so that the
force it puts into the structure drops out at the structure's resonances as
it does on a real test:

- a low-mass armature on a slide along the shaker axis, held by a soft
  suspension (flexures), driven by a ``motor`` actuator on that slide (the
  voice coil: force = gain x amplifier output);
- a stinger from the armature to the load cell: a spatial tendon with axial
  stiffness and a little damping (a real stinger is stiff axially and soft in
  bending; a tendon carries force along its line only);
- the load cell: a small body fixed to the end effector, whose ``force``
  sensor reads the force the stinger puts through it (docs/facts.md: a force
  applied directly by an actuator would be invisible to a force sensor).

Orientations A-F of thesis Figure 3.4 are defined relative to the arm at the
test posture: A radial (from the waist axis out to the end effector), B
tangential, C vertical (downwards), D, E, F the three 45 degree obliques
between A and B, A and C, B and C. The figure gives no numbers; these are ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "ORIENTATIONS",
    "ShakerSettings",
    "add_accelerometers",
    "add_load_cell",
    "add_shaker",
    "orientation_vector",
]

ORIENTATIONS = ("A", "B", "C", "D", "E", "F")


@dataclass(frozen=True)
class ShakerSettings:
    """Physical shaker parameters (plausible for a 50 lbf modal shaker).

    Attributes
    ----------
    armature_mass : float
        [kg] (low-mass armature).
    suspension_hz : float
        Natural frequency of the armature on its suspension, alone [Hz].
    suspension_damping : float
        Damping ratio of that suspension.
    stinger_stiffness : float
        Axial stiffness of the stinger [N/m]; its mode with the armature
        (about 250 Hz) lies well above the 100 Hz band.
    stinger_damping : float
        [N s/m].
    stinger_length : float
        [m].
    load_cell_mass : float
        [kg], the part of the load cell on the structure side.
    force_per_volt : float
        Shaker force per volt of amplifier output [N/V].
    """

    armature_mass: float = 0.2
    suspension_hz: float = 4.0
    suspension_damping: float = 0.1
    stinger_stiffness: float = 5.0e5
    stinger_damping: float = 20.0
    stinger_length: float = 0.15
    load_cell_mass: float = 0.03
    force_per_volt: float = 20.0


def orientation_vector(name: str, p_ee: np.ndarray, p_axis: np.ndarray) -> np.ndarray:
    """Unit vector of an input orientation (world frame), pointing from shaker to robot.

    Parameters
    ----------
    name : {"A", ..., "F"}
        Orientation of thesis Figure 3.4.
    p_ee : array, shape (3,)
        Where the stinger meets the robot, world frame [m].
    p_axis : array, shape (3,)
        A point on the waist axis, world frame [m].

    Returns
    -------
    array, shape (3,)
        Unit vector in the world frame [-].
    """
    if name not in ORIENTATIONS:
        raise ValueError(f"orientation: one of {', '.join(ORIENTATIONS)}, got {name!r}")
    r = np.asarray(p_ee, float) - np.asarray(p_axis, float)
    r[2] = 0.0
    if np.linalg.norm(r) < 1e-9:
        raise ValueError("orientation: the end effector is on the waist axis")
    radial = r / np.linalg.norm(r)
    down = np.array([0.0, 0.0, -1.0])
    tangential = np.cross(np.array([0.0, 0.0, 1.0]), radial)
    vecs = {
        "A": radial,
        "B": tangential,
        "C": down,
        "D": radial + tangential,
        "E": radial + down,
        "F": tangential + down,
    }
    v = vecs[name]
    return v / np.linalg.norm(v)


def _quat_z_to(u: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) rotating the z axis onto unit vector ``u``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, u))
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, u)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


def add_load_cell(
    host: mujoco.MjsBody,
    point: np.ndarray,
    settings: ShakerSettings,
    *,
    site_quat: np.ndarray | None = None,
) -> mujoco.MjsBody:
    """The structure side of the load cell: body ``load_cell`` with its mass and site.

    Parameters
    ----------
    host : mujoco.MjsBody
        The body it is fixed to.
    point : array, shape (3,)
        Where, in the host's frame [m].
    settings : ShakerSettings
        Gives ``load_cell_mass``.
    site_quat : array, shape (4,), optional
        Attitude (w, x, y, z) of site ``load_cell`` in the body (its z axis is
        the measuring axis); default the body's attitude.

    Returns
    -------
    mujoco.MjsBody
        The new body ``load_cell`` (child of ``host``).
    """
    cell = host.add_body(name="load_cell", pos=list(np.asarray(point, float)))
    cell.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.008, 0, 0],
        contype=0,
        conaffinity=0,
        rgba=[0.2, 0.6, 0.2, 1],
    )
    cell.mass = settings.load_cell_mass
    cell.inertia = [1e-6, 1e-6, 1e-6]
    cell.explicitinertial = True
    quat = [1.0, 0.0, 0.0, 0.0] if site_quat is None else list(site_quat)
    cell.add_site(name="load_cell", pos=[0, 0, 0], size=[0.004, 0, 0], quat=quat)
    return cell


def add_shaker(
    spec: mujoco.MjSpec,
    *,
    body: str,
    point: np.ndarray,
    point_world: np.ndarray,
    direction: np.ndarray,
    R_world_body: np.ndarray,
    settings: ShakerSettings | None = None,
) -> mujoco.MjSpec:
    """Attach a shaker pushing along ``direction`` at ``point`` of ``body``.

    Parameters
    ----------
    spec : mujoco.MjSpec
        Edited in place.
    body : str
        Body carrying the load cell (e.g. ``"ee"``).
    point : array, shape (3,)
        Attachment point in that body's frame [m].
    point_world : array, shape (3,)
        The same point in the world at the test posture [m] (where the
        shaker is set up on the floor).
    direction : array, shape (3,)
        Unit vector from the shaker towards the robot (world).
    R_world_body : array, shape (3, 3)
        Attitude of ``body`` at the test posture, so that the load cell's
        axis is the stinger's.
    settings : ShakerSettings, optional
        Physical parameters; default ``ShakerSettings()``.

    Returns
    -------
    mujoco.MjSpec
        ``spec`` itself, edited.

    Notes
    -----
    The model gains: bodies ``shaker_armature`` and ``load_cell``, joint
    ``shaker_slide``, tendon ``stinger``, actuator ``shaker`` (ctrl in volts
    of amplifier output) and force sensor ``load_cell_force`` (3 components in
    the load cell's site frame, whose z axis is ``direction``).
    """
    s = settings or ShakerSettings()
    u = np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u)
    host = spec.body(body)
    if host is None:
        raise ValueError(f"shaker: no body {body!r} in the spec")
    quat_world = _quat_z_to(u)
    # load cell: a small body on the structure, its site z axis along the stinger
    # the site's z axis along the stinger: the body's attitude at the posture is given
    R = np.asarray(R_world_body, float)
    add_load_cell(host, point, s, site_quat=_quat_z_to(R.T @ u))
    base = np.asarray(point_world, float) - s.stinger_length * u
    arm = spec.worldbody.add_body(name="shaker_armature", pos=list(base), quat=list(quat_world))
    arm.mass = s.armature_mass
    arm.inertia = [1e-4, 1e-4, 1e-4]
    arm.explicitinertial = True
    arm.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.02, 0.01, 0],
        contype=0,
        conaffinity=0,
        rgba=[0.3, 0.3, 0.6, 1],
    )
    w = 2 * np.pi * s.suspension_hz
    arm.add_joint(
        name="shaker_slide",
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=[0, 0, 1],
        stiffness=s.armature_mass * w**2,
        damping=2 * s.suspension_damping * s.armature_mass * w,
    )
    arm.add_site(name="stinger_armature", pos=[0, 0, 0], size=[0.003, 0, 0])
    ten = spec.add_tendon(
        name="stinger",
        stiffness=s.stinger_stiffness,
        damping=s.stinger_damping,
        springlength=[s.stinger_length, s.stinger_length],
    )
    ten.wrap_site("stinger_armature")
    ten.wrap_site("load_cell")
    act = spec.add_actuator(name="shaker", target="shaker_slide", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_motor()
    act.gear = [s.force_per_volt, 0, 0, 0, 0, 0]
    spec.add_sensor(
        name="load_cell_force",
        type=mujoco.mjtSensor.mjSENS_FORCE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname="load_cell",
    )
    return spec


def add_accelerometers(
    spec: mujoco.MjSpec,
    accelerometers: dict[str, tuple[str, tuple[float, float, float]]],
    *,
    mujoco_sensor: bool = False,
) -> mujoco.MjSpec:
    """Triaxial accelerometers on bodies: their sites and the sensors that record their motion.

    The lab's accelerometer reads the specific force of the simulated motion
    (:mod:`bench.vibration.accelerometer`) from a ``framepos`` sensor of each
    site, ``<name>_pos`` (world position, 3 rows [m]), and a ``framequat``
    sensor of each carrying body's frame, ``<body>_attitude`` (4 rows, shared
    by the body's accelerometers); the site frame is the body's frame. The
    ``framepos`` sensors come first and in a row, so that the compiled pass
    reads their rows as one contiguous block.

    Parameters
    ----------
    spec : mujoco.MjSpec
        Edited in place.
    accelerometers : dict
        ``name -> (body, position in the body's frame [m])``: the site names.
    mujoco_sensor : bool
        Also MuJoCo's own ``accelerometer`` sensor ``<name>_acc`` per site (3
        rows [m/s^2], site frame, gravity included), which on the implicit
        integrators reads ``M^-1 f``, not the integrated motion: for
        comparisons only (docs/accelerometer.md).

    Returns
    -------
    mujoco.MjSpec
        ``spec`` itself, edited.
    """
    for name, (body, pos) in accelerometers.items():
        host = spec.body(body)
        if host is None:
            raise ValueError(f"accelerometer {name}: no body {body!r} in the spec")
        host.add_site(name=name, pos=list(np.asarray(pos, float)), size=[0.004, 0, 0])
        spec.add_sensor(
            name=f"{name}_pos",
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=name,
        )
    for body in dict.fromkeys(b for b, _ in accelerometers.values()):
        spec.add_sensor(
            name=f"{body}_attitude",
            type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
            objtype=mujoco.mjtObj.mjOBJ_XBODY,
            objname=body,
        )
    if mujoco_sensor:
        for name in accelerometers:
            spec.add_sensor(
                name=f"{name}_acc",
                type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=name,
            )
    return spec
