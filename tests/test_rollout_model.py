"""The rollout's model: collision detection off only where no contact can occur, same numbers."""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

from bench.dynamics import modal_posture
from bench.robot.a4 import a4_nominal
from bench.vibration.rig import MODAL_LOCATIONS, build_rig
from bench.vibration.shaker_test import _state, rollout_model

CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

_XML = """<mujoco><worldbody><geom type="plane" size="1 1 .1" {plane}/>
<body pos="0 0 .2"><freejoint/><geom name="ball" type="sphere" size=".05" {ball}/></body>
</worldbody>{pair}</mujoco>"""


def _model(plane: str = "", ball: str = "", pair: str = "") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(_XML.format(plane=plane, ball=ball, pair=pair))


def test_the_lab_rig_rolls_out_bit_for_bit_the_same_without_collision_detection():
    rig = build_rig(a4_nominal(), modal_posture(), orientation="B", accelerometers=MODAL_LOCATIONS)
    fast = rollout_model(rig.model)
    assert fast is not rig.model and fast.opt.disableflags & CONTACT
    assert not rig.model.opt.disableflags & CONTACT  # the rig's own model is left alone
    n = 3000
    ctrl = np.tile(rig.ctrl, (2, n, 1))
    t = np.arange(n) * rig.model.opt.timestep
    drive = [0.3 * np.sin(2 * np.pi * 40 * t), 0.2 * np.sin(2 * np.pi * 9 * t)]
    ctrl[:, :, rig.shaker_index] = drive
    s0 = np.tile(_state(rig), (2, 1))
    st0, sd0 = rollout.rollout(rig.model, [mujoco.MjData(rig.model)], s0, ctrl)
    st1, sd1 = rollout.rollout(fast, [mujoco.MjData(fast)], s0, ctrl)
    assert np.array_equal(st0, st1) and np.array_equal(sd0, sd1)
    assert np.ptp(sd0[..., 3:]) > 0  # the accelerometers did move


def test_models_that_can_touch_keep_their_collisions():
    ball_on_plane = _model()  # MuJoCo's default contype = conaffinity = 1
    assert rollout_model(ball_on_plane) is ball_on_plane
    no_affinity = _model('contype="1" conaffinity="0"', 'contype="1" conaffinity="0"')
    assert rollout_model(no_affinity) is no_affinity  # conservative: any contype or affinity
    pair = '<contact><pair geom1="ball" geom2="floor"/></contact>'
    off_geom = 'contype="0" conaffinity="0"'
    explicit = _model(f'name="floor" {off_geom}', off_geom, pair)
    assert rollout_model(explicit) is explicit  # an explicit pair ignores contype
    none = _model('contype="0" conaffinity="0"', 'contype="0" conaffinity="0"')
    assert rollout_model(none).opt.disableflags & CONTACT
    # where bodies touch, collisions off would change the motion: the ball falls through
    off = _model()
    off.opt.disableflags |= CONTACT
    s0 = np.zeros((1, mujoco.mj_stateSize(off, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    d = mujoco.MjData(ball_on_plane)
    mujoco.mj_getState(ball_on_plane, d, s0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    z_on = rollout.rollout(ball_on_plane, [d], s0, nstep=800)[0][0, -1, 3]
    z_off = rollout.rollout(off, [mujoco.MjData(off)], s0, nstep=800)[0][0, -1, 3]
    assert z_on > 0.04 > z_off  # state: time, then qpos (x, y, z, ...)
