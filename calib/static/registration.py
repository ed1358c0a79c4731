"""Registration: the measuring instrument's and the tool's placement, and what the data fix of them.

The world frame of a calibration is the measuring instrument's frame (a laser
tracker's, a motion-capture system's, a CMA's), so the first shape transform
``S1`` is where the robot base stands in it, and the last, ``S(n+1)``, is
where the measured tool (the frame of the sites on the last link) sits on the
flange. Both are ordinary parameters: the automatic base set estimates them
by default, with everything else. What the data can fix of them depends on
the robot and the measurements; typically, with positions only:

- the instrument placement loses the rotation about the first joint's axis
  to that joint's zero offset (for a revolute first joint: only the sum is
  seen) and the shift along that axis to the next slot's offset along it;
- the tool is fully determined by three or more non-collinear sites; with a
  single site only the site's position is, not the tool's rotation about it.

:func:`registration_verdicts` reads the verdict for the model and data at hand
off the null space of the column-scaled Jacobian: how many of each
transform's six directions the data determine on their own, which of its
parameters are identifiable, and the identifiable combinations that tie the
others to the rest of the robot.
"""

from __future__ import annotations

import numpy as np

from calib.kinematics.model import SHAPE_NAMES, RobotModel
from calib.static.identifiability import IdentifiabilityReport

__all__ = ["registration_verdicts"]


def _rank(A: np.ndarray, tol: float = 1e-6) -> int:
    if A.size == 0:
        return 0
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > tol * max(s[0], 1e-300)))


def registration_verdicts(report: IdentifiabilityReport, model: RobotModel) -> tuple[str, ...]:
    """What the data determine of the instrument placement (slot 1) and the tool (slot n + 1).

    Parameters
    ----------
    report : IdentifiabilityReport
        The analysis of the candidates (:func:`calib.static.base.select_base`).
    model : RobotModel
        The structure (slot numbering).

    Returns
    -------
    tuple of str
        One line per transform among the candidates, e.g. ``"instrument
        placement S1 (a1 b1 c1 alpha1 beta1 gamma1): 4 of 6 directions
        determined by the data alone; identifiable: a1, b1, beta1, gamma1;
        alpha1, theta01: only alpha1 + theta01 is identifiable; ..."``.
    """
    n = model.n_joints
    out = []
    for slot, what in ((1, "instrument placement"), (n + 1, "tool")):
        names = [f"{b}{slot}" for b in SHAPE_NAMES]
        cols = [report.names.index(x) for x in names if x in report.names]
        if not cols:
            continue
        # a combination of this slot's parameters alone is identifiable iff it is
        # orthogonal to the null space restricted to the slot's rows
        k = len(cols) - _rank(report.null_space[cols])
        ident = [report.names[c] for c in cols if report.identifiable[c]]
        others = {report.names[c] for c in cols if not report.identifiable[c]}
        parts = [
            f"{what} S{slot} ({' '.join(report.names[c] for c in cols)}): {k} of {len(cols)} "
            "directions determined by the data alone",
            "identifiable: " + (", ".join(ident) if ident else "none on its own"),
        ]
        parts += [g.describe() for g in report.groups if others & set(g.names)]
        out.append("; ".join(parts))
    return tuple(out)
