"""Design table of the compliant A4's joints: role, design damping ratio, tuning start.

Input of the offline tuner (``tools/tune_a4_stiffness.py``); its output is
``A4_VIBRATION_COMPLIANCE`` in ``bench/dynamics/spec.py``, in the order of
:data:`A4_VIBRATION_DESIGN`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["A4_VIBRATION_DESIGN", "JointDesign"]


@dataclass(frozen=True)
class JointDesign:
    """Design of one compliant joint: its role, damping ratio and tuning start.

    Attributes
    ----------
    slot : int
        As in :class:`~bench.robot.compliance.CompliantJoint`.
    kind : {"hinge", "slide"}
        As in :class:`~bench.robot.compliance.CompliantJoint`.
    axis : {"x", "y", "z"}
        As in :class:`~bench.robot.compliance.CompliantJoint`.
    role : str
        What physical compliance the joint stands for.
    damping_ratio : float
        Design damping ratio [-]: a mode's damping ratio is the strain-energy
        weighted mean of its joints' ratios (see :func:`tune_to_table_3_1`).
    tuned : bool
        Whether :func:`tune_to_table_3_1` adjusts its stiffness (else fixed).
    stiffness : float
        Start of the tuning (or the fixed value) [N m/rad] or [N/m].
    """

    slot: int
    kind: str
    axis: str
    role: str
    damping_ratio: float
    tuned: bool
    stiffness: float

    @property
    def name(self) -> str:
        """MuJoCo joint name ``c<slot>_<kind>_<axis>``."""
        return f"c{self.slot}_{self.kind}_{self.axis}"


#: The sixteen compliant joints (MuJoCo allows 6 dofs per body: 5 + the chain
#: joint in ``link1..link3``). Which ones are tuned into Table 3.1's band was
#: chosen so that no two strongly inertia-coupled coordinates are both soft
#: (e.g. the elbow translation along the upper arm, ``b2``, moves the lower
#: arm like the elbow windup does at an elbow angle of 90 deg); the stiff ones
#: are still coordinates (their parameter vibration is small, as the thesis
#: found for ``b2``). Starting stiffnesses are round engineering guesses.
A4_VIBRATION_DESIGN: tuple[JointDesign, ...] = (
    JointDesign(
        1, "slide", "x", "base mounting, along world x (its softer direction)", 0.02, True, 428500.0
    ),
    JointDesign(1, "slide", "y", "base mounting, along world y", 0.02, True, 1145000.0),
    JointDesign(
        1, "hinge", "x", "base tilt about world x (pedestal, base bearing)", 0.02, True, 14860.0
    ),
    JointDesign(1, "hinge", "y", "base tilt about world y", 0.02, True, 34900.0),
    JointDesign(
        1, "hinge", "z", "waist drive windup (harmonic drive; = theta01)", 0.03, True, 3042000.0
    ),
    JointDesign(2, "slide", "x", "upper arm lateral bending at the elbow", 0.02, True, 47290.0),
    JointDesign(2, "slide", "y", "upper arm axial / elbow bearing radial", 0.02, True, 1527000.0),
    JointDesign(2, "slide", "z", "upper arm vertical bending at the elbow", 0.02, True, 45000000.0),
    JointDesign(
        2,
        "hinge",
        "x",
        "elbow bearing tilt about the axis across the upper arm",
        0.02,
        True,
        5717.0,
    ),
    JointDesign(
        2, "hinge", "z", "elbow drive windup (harmonic drive; = theta02)", 0.03, True, 4085.0
    ),
    JointDesign(3, "slide", "x", "lower arm lateral bending at the quill", 0.02, True, 513200.0),
    JointDesign(
        3, "slide", "y", "lower arm axial / quill bearing along the arm", 0.02, True, 25270.0
    ),
    JointDesign(
        3, "slide", "z", "quill drive axial (screw and chain; = theta03)", 0.03, True, 165200.0
    ),
    JointDesign(
        3, "hinge", "x", "quill longitudinal bending (tip along the lower arm)", 0.01, True, 8525.0
    ),
    JointDesign(
        3, "hinge", "y", "quill lateral bending (tip across the lower arm)", 0.01, True, 4134.0
    ),
    JointDesign(
        4,
        "hinge",
        "z",
        "wrist drive windup (harmonic drive and chain; = theta04)",
        0.03,
        True,
        168.3,
    ),
)
