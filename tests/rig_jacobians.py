"""``mj_jacSite`` of a vibration rig's site at the rig's equilibrium, for the tests.

The independent reference several tests compare calib's Jacobians and the lab's
exact FRFs with: MuJoCo's own site Jacobian at the state the rig is built at.
"""

from __future__ import annotations

import mujoco
import numpy as np


def equilibrium_site_jacobian(rig, site: str = "ee"):
    """``(jp, jr, data, site id)``: ``mj_jacSite`` at ``rig.qpos``, ``rig.ctrl`` (forward done)."""
    m = rig.model
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = rig.qpos, rig.ctrl
    mujoco.mj_forward(m, d)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, sid)
    return jp, jr, d, sid
