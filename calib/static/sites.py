"""What the data say about measurement sites whose coordinates are estimated.

A site with ``estimate = true`` contributes three parameters (``<site>.x``,
``.y``, ``.z``, numbered from 55). Its coordinates trade off against the
shape parameters of the link that carries it: a single site on the end
effector can be moved anywhere in the end-effector frame if ``a, b, c`` of
that slot move with it; three sites can be moved together rigidly (six
directions) if the slot's whole shape moves with them, but the triangle they
form, its three side lengths, is seen by the data. This module reads those
verdicts off the null space of the column-scaled Jacobian and puts them in
words.
"""

from __future__ import annotations

import numpy as np

from calib.kinematics.model import RobotModel
from calib.static.identifiability import IdentifiabilityReport

__all__ = ["site_verdicts"]


def _rank(A: np.ndarray, tol: float = 1e-6) -> int:
    if A.size == 0:
        return 0
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > tol * max(s[0], 1e-300))) if s.size else 0


def _rigid_generators(xyz: list[np.ndarray]) -> np.ndarray:
    """Coordinate changes of the sites under the six rigid motions, shape (3 k, 6)."""
    G = np.zeros((3 * len(xyz), 6))
    for i, p in enumerate(xyz):
        G[3 * i : 3 * i + 3, :3] = np.eye(3)
        for a, e in enumerate(np.eye(3)):
            G[3 * i : 3 * i + 3, 3 + a] = np.cross(e, p)
    return G


def site_verdicts(report: IdentifiabilityReport, model: RobotModel) -> list[str]:
    """One sentence per link carrying estimated sites among ``report.names``.

    Parameters
    ----------
    report : IdentifiabilityReport
        Analysis of a Jacobian whose columns are named parameters of ``model``.
    model : RobotModel
        The model the sites belong to.

    Returns
    -------
    list of str
        The verdicts in words.
    """
    out = []
    # null space on unscaled parameters: N_u = D^-1 N
    D = np.where(report.column_norms > 0, report.column_norms, 1.0)
    N = report.null_space / D[:, None]
    for link in sorted({s.link for s in model.sites if s.estimate}):
        sites = [s for s in model.sites if s.estimate and s.link == link]
        cols, xyz, names = [], [], []
        for s in sites:
            idx = [
                report.names.index(f"{s.name}.{a}")
                for a in "xyz"
                if f"{s.name}.{a}" in report.names
            ]
            if len(idx) == 3:
                cols += idx
                xyz.append(s.xyz)
                names.append(s.name)
        if not cols:
            continue
        k = len(cols)
        NS = N[cols]
        d = _rank(NS)
        label = ", ".join(names) + f" (slot {link})"
        if d == 0:
            out.append(f"{label}: all {k} coordinates are identifiable")
            continue
        G = _rigid_generators(xyz)
        rigid = _rank(np.hstack([G, NS])) == _rank(G)
        if len(names) == 1 and d == 3:
            out.append(
                f"{label}: its position is not identifiable apart from the shape of "
                f"slot {link} (a{link}, b{link}, c{link} absorb any change of it)"
            )
        elif rigid and d == _rank(G) and len(names) >= 3:
            figure = "triangle" if len(names) == 3 else "figure"
            out.append(
                f"{label}: the {figure} they form (the distances between them) is "
                f"identifiable; its pose relative to the frame of slot {link} is not "
                f"({d} directions, absorbed by the shape parameters of slot {link})"
            )
        elif rigid:
            out.append(
                f"{label}: {k - d} of {k} coordinate combinations are identifiable; "
                f"the other {d} are rigid motions of the sites together, which the "
                f"chain's parameters absorb (the distances between them are identifiable)"
            )
        else:
            out.append(
                f"{label}: {k - d} of {k} coordinate combinations are identifiable; "
                f"{d} directions are not"
            )
    return out
