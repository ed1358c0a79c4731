"""Parameter names and numbers (docs/design.md, "Parameter numbering").

Table 2.1 numbers: shape parameters ``6 (i - 1) + 1 .. 6 i`` for slot ``i``
(1..42 for up to seven slots), ``theta0_j`` ``42 + j`` (43..48), ``k_j``
``48 + j`` (49..54). Coordinates of sites marked ``estimate`` are numbered
from 55 on, three per site in file order (``<site>.x``, ``<site>.y``,
``<site>.z``). Polynomial transducer terms ``k<j>_<p>`` (coefficient of
``V_j ** p``, ``p >= 2``) are numbered ``100 + 6 (p - 2) + j``.

Chains of 7 to 12 joints keep every number above for slots 1..7 and joints
1..6 and number the rest from 1000: shape of slot ``i >= 8`` ``1000 + 6 (i -
8) + 1 ..`` (1001..1036), ``theta0_j`` ``1100 + j`` and ``k_j`` ``1200 + j``
for ``j >= 7``, ``k<j>_<p>`` ``1300 + 12 (p - 2) + j``.

Compliance terms (docs/compliance.md): ``C_<q>``, the deflection of the
shape or ``theta0`` parameter ``q`` per unit of the generalized force it
carries, is numbered ``10000 + number(q)`` (``C_alpha2`` is 10010,
``C_theta07`` 11107). A parameter's number depends on its name only, never
on ``n``; names are the primary key.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the model builds its parameters here; no import at run time
    from calib.kinematics.model import RobotModel

__all__ = [
    "COMPLIANCE_OFFSET",
    "MAX_SITE_PARAMETERS",
    "SHAPE_NAMES",
    "Parameter",
    "Quantity",
    "build_parameters",
    "compliance_name",
    "parameter_number",
]

SHAPE_NAMES = ("a", "b", "c", "alpha", "beta", "gamma")
MAX_SITE_PARAMETERS = 45  # numbers 55..99, before the polynomial terms at 101
#: number of ``C_<q>`` = COMPLIANCE_OFFSET + number of ``q``
COMPLIANCE_OFFSET = 10000


class Quantity(Enum):
    """Physical quantity of a parameter, which fixes its display unit."""

    LENGTH = "length"
    ANGLE = "angle"
    #: joint variable per transducer unit (``k``): angle or length per reading
    SLOPE_ANGLE = "angle/reading"
    SLOPE_LENGTH = "length/reading"
    #: compliance of an angle parameter [rad/(N m)] or of a length parameter [m/N]
    COMPLIANCE_ANGLE = "angle/moment"
    COMPLIANCE_LENGTH = "length/force"


@dataclass(frozen=True)
class Parameter:
    """One scalar model parameter.

    Attributes
    ----------
    name : str
        Thesis-style name, e.g. ``"a1"``, ``"theta02"``, ``"k3"``, ``"ball1.x"``,
        ``"C_alpha2"``.
    number : int
        Thesis number (Table 2.1) or the extension numbers in the module doc.
    kind : str
        ``"shape"``, ``"theta0"``, ``"k"``, ``"poly"``, ``"site"`` or ``"compliance"``.
    index : int
        Position in :meth:`RobotModel.vector`.
    quantity : Quantity
        Physical quantity, which fixes the unit.
    slot : int
        Shape slot (1-based) for shape parameters, joint (1-based) for
        transducer parameters, site link slot for site coordinates, the
        deflected parameter's slot or joint for compliance terms.
    component : int
        Which of the six shape values, the polynomial power, or the site axis
        (for a compliance term: its parameter's component).
    target : str
        For a compliance term the name of the parameter it deflects; else ``""``.
    """

    name: str
    number: int
    kind: str
    index: int
    quantity: Quantity
    slot: int
    component: int
    target: str = ""


def parameter_number(kind: str, index: int, power: int = 0) -> int:
    """Number of a shape, ``theta0``, ``k`` or polynomial parameter (module doc).

    Table 2.1 numbers for slots 1..7 and joints 1..6; the documented extension
    from 1000 on for slots 8..13 and joints 7..12.

    Parameters
    ----------
    kind : str
        ``"shape"`` (``index = 6 (slot - 1) + component``, 0-based), ``"theta0"``,
        ``"k"`` or ``"poly"`` (``index`` the 1-based joint).
    index : int
        As described for ``kind``.
    power : int, optional
        Power of ``V`` of a polynomial term (2, 3, ...).

    Returns
    -------
    int
    """
    if kind == "shape":
        return index + 1 if index < 42 else 1000 + index - 42 + 1
    small = index <= 6
    if kind == "theta0":
        return 42 + index if small else 1100 + index
    if kind == "k":
        return 48 + index if small else 1200 + index
    if kind == "poly":
        return 100 + 6 * (power - 2) + index if small else 1300 + 12 * (power - 2) + index
    raise ValueError(f"kind: expected shape, theta0, k or poly, got {kind!r}")


def compliance_name(target: str) -> str:
    """Name of the compliance term of parameter ``target`` (``"alpha2"`` -> ``"C_alpha2"``).

    Parameters
    ----------
    target : str
        A shape or ``theta0`` parameter name.

    Returns
    -------
    str
    """
    return f"C_{target}"


def build_parameters(model: RobotModel) -> tuple[Parameter, ...]:
    """Every scalar parameter of ``model``, in the order of ``model.vector()``.

    Parameters
    ----------
    model : RobotModel
        Supplies joints, sites, polynomial degree and compliance terms.

    Returns
    -------
    tuple of Parameter
        Shape, ``theta0``, ``k``, estimated site coordinates, polynomial
        terms, then compliance terms (in the model's order).
    """
    n = model.n_joints
    out: list[Parameter] = []

    def add(name, number, kind, quantity, slot, component, target=""):
        out.append(Parameter(name, number, kind, len(out), quantity, slot, component, target))

    for slot in range(1, n + 2):
        for c, base in enumerate(SHAPE_NAMES):
            q = Quantity.LENGTH if c < 3 else Quantity.ANGLE
            number = parameter_number("shape", 6 * (slot - 1) + c)
            add(f"{base}{slot}", number, "shape", q, slot, c)
    for j in range(1, n + 1):
        q = Quantity.ANGLE if model.joints[j - 1] == "R" else Quantity.LENGTH
        add(f"theta0{j}", parameter_number("theta0", j), "theta0", q, j, 0)
    for j in range(1, n + 1):
        q = Quantity.SLOPE_ANGLE if model.joints[j - 1] == "R" else Quantity.SLOPE_LENGTH
        add(f"k{j}", parameter_number("k", j), "k", q, j, 1)
    number = 55
    for s in model.sites:
        if s.estimate:
            for c, axis in enumerate("xyz"):
                add(f"{s.name}.{axis}", number, "site", Quantity.LENGTH, s.link, c)
                number += 1
    for d in range(model.poly.shape[1]):
        power = d + 2
        for j in range(1, n + 1):
            q = Quantity.SLOPE_ANGLE if model.joints[j - 1] == "R" else Quantity.SLOPE_LENGTH
            add(f"k{j}_{power}", parameter_number("poly", j, power), "poly", q, j, power)
    by_name = {p.name: p for p in out}
    for term in model.compliance:
        t = by_name.get(term.parameter)
        if t is None or t.kind not in ("shape", "theta0"):
            raise ValueError(
                f"compliance {term.parameter!r}: expected a shape or theta0 parameter of the model"
            )
        q = (
            Quantity.COMPLIANCE_ANGLE
            if t.quantity is Quantity.ANGLE
            else Quantity.COMPLIANCE_LENGTH
        )
        number = COMPLIANCE_OFFSET + t.number
        add(compliance_name(t.name), number, "compliance", q, t.slot, t.component, t.name)
    return tuple(out)
