"""Robot model in the thesis' extended shape/pair notation, and its parameters.

A serial chain of ``n`` joints is ``T = S1 J1 S2 J2 ... Sn Jn S(n+1)`` with
``S_i = Trans(a_i, b_i, c_i) Rz(alpha_i) Ry(beta_i) Rx(gamma_i)`` and ``J_i``
either ``Rz(theta_i)`` (revolute, ``R``) or ``Trans_z(theta_i)`` (prismatic,
``P``); joint variables come from transducer readings through eq. 2.4,
``theta_i = k_i V_i + theta0_i`` (plus optional polynomial terms, thesis 2.4).

Frames: slot ``i <= n`` is the frame of link ``i`` (after ``S_i J_i``); slot
``n + 1`` is the end-effector frame (after ``S(n+1)``). A site is a point
fixed in one slot's frame.

Parameter names and numbers (Table 2.1 and its extensions: more joints,
compliance terms) are :mod:`calib.kinematics.numbering`. Optional static
tables (body masses, compliance terms: docs/compliance.md) are
:mod:`calib.kinematics.static_terms`. All values are SI inside (m, rad, kg).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.kinematics.numbering import (
    MAX_SITE_PARAMETERS,
    SHAPE_NAMES,
    Parameter,
    Quantity,
    build_parameters,
    parameter_number,
)
from calib.kinematics.static_terms import BodyMass, ComplianceTerm
from calib.units import ANGLE_UNITS, LENGTH_UNITS

__all__ = [
    "ANGLE_UNITS",
    "LENGTH_UNITS",
    "MAX_JOINTS",
    "SHAPE_NAMES",
    "BodyMass",
    "ChainNames",
    "ComplianceTerm",
    "Parameter",
    "Quantity",
    "RobotModel",
    "Site",
    "parameter_number",
]

MAX_JOINTS = 12


@dataclass(frozen=True, eq=False)
class Site:
    """A measurement site: a point fixed in the frame of one link slot.

    Attributes
    ----------
    name : str
        Unique name, without commas or surrounding spaces.
    link : int
        Shape slot 1..n+1 whose frame holds the point (see the module doc).
    xyz : array, shape (3,)
        Coordinates in that frame [m].
    estimate : bool
        Whether the coordinates are unknown parameters (numbered from 55).
    """

    name: str
    link: int
    xyz: np.ndarray
    estimate: bool = False

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.strip() or "," in self.name:
            raise ValueError(
                f"site name {self.name!r}: expected a non-empty name without "
                "commas or surrounding spaces"
            )
        xyz = np.asarray(self.xyz, dtype=float)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise ValueError(f"site {self.name!r}: xyz must be three finite numbers")
        object.__setattr__(self, "xyz", xyz)


def _check_name(name: str, what: str) -> None:
    if not isinstance(name, str) or not name or name != name.strip() or "," in name:
        raise ValueError(f"{what} {name!r}: expected a non-empty name without commas or spaces")


@dataclass(frozen=True, eq=False)
class ChainNames:
    """Names, joint axes and limits of the robot file a model was imported from.

    The frame of slot ``i`` (1..n) is the frame of link ``links[i - 1]``
    turned by the fixed rotation ``A_i`` that takes ``z`` to ``axes[i - 1]``
    (:func:`calib.kinematics.transforms.rotation_z_to`): ``T_world_slot(i) =
    T_world_link(i) A_i``. Slot ``n + 1`` is the frame of link ``tip`` and the
    world frame is the frame of link ``base``. Exporters write these names back.

    Attributes
    ----------
    base : str
        Link whose frame is the world frame (slot 0).
    tip : str
        Link whose frame is slot ``n + 1`` (may be ``links[-1]``).
    joints : tuple of str
        The ``n`` joint names, unique.
    links : tuple of str
        The ``n`` child links of the joints, unique, none equal to ``base``.
    axes : array, shape (n, 3)
        Unit joint axes in the link frames.
    lower, upper : array, shape (n,)
        Joint limits [rad] or [m] of the joint variable (``-inf``/``inf``: none).
    """

    base: str
    tip: str
    joints: tuple[str, ...]
    links: tuple[str, ...]
    axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.joints)
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "links", tuple(self.links))
        for name in (self.base, self.tip, *self.links):
            _check_name(name, "link")
        for name in self.joints:
            _check_name(name, "joint")
        if len(set(self.joints)) != n:
            raise ValueError("chain joints: names must be unique")
        if len(self.links) != n or len({self.base, *self.links}) != n + 1:
            raise ValueError(f"chain links: expected {n} unique names other than the base")
        if self.tip == self.base or (self.tip in self.links and self.tip != self.links[-1]):
            raise ValueError(f"chain tip {self.tip!r}: expected the last link or a new one")
        axes = np.array(self.axes, dtype=float)
        if axes.shape != (n, 3) or not np.all(np.isfinite(axes)):
            raise ValueError(f"chain axes: expected {n} finite 3-vectors")
        if np.any(np.abs(np.linalg.norm(axes, axis=1) - 1.0) > 1e-12):
            raise ValueError("chain axes: expected unit vectors")
        object.__setattr__(self, "axes", axes)
        for what in ("lower", "upper"):
            lim = np.array(getattr(self, what), dtype=float)
            if lim.shape != (n,) or np.any(np.isnan(lim)):
                raise ValueError(f"chain {what}: expected {n} numbers")
            object.__setattr__(self, what, lim)
        if np.any(self.lower > self.upper):
            raise ValueError("chain limits: expected lower <= upper")


def _as_array(value, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{what}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: values must be finite")
    return arr


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A serial manipulator in shape/pair notation with its transducer model.

    Attributes
    ----------
    name : str
        Name of the robot.
    joints : str
        One letter per joint, ``R`` (revolute) or ``P`` (prismatic).
    shape : array, shape (n + 1, 6)
        ``a b c`` [m], ``alpha beta gamma`` [rad] per slot.
    theta0 : array, shape (n,)
        Zero offsets [rad] or [m].
    k : array, shape (n,)
        Slopes, joint units per reading unit.
    poly : array, shape (n, d)
        Coefficients of ``V ** 2 .. V ** (d + 1)`` (eq. 2.4 extended); ``d`` may be 0.
    sites : tuple of Site
        Measurement sites (unique names).
    length_unit, angle_unit : str
        Units of the model file; used for display and files only.
    chain : ChainNames or None
        Link and joint names of the robot file the model came from, if any.
    masses : tuple of BodyMass
        Optional mass table (at most one per slot): what gravity loads the
        compliance terms with (docs/compliance.md).
    compliance : tuple of ComplianceTerm
        Optional compliance terms ``C_q`` (parameters ``C_<q>``, numbered
        ``10000 + number(q)``); empty by default, and then the parameters
        are exactly those of a rigid model.
    """

    name: str
    joints: str
    shape: np.ndarray
    theta0: np.ndarray
    k: np.ndarray
    poly: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    sites: tuple[Site, ...] = ()
    length_unit: str = "m"
    angle_unit: str = "rad"
    chain: ChainNames | None = None
    masses: tuple[BodyMass, ...] = ()
    compliance: tuple[ComplianceTerm, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.joints)
        if not 1 <= n <= MAX_JOINTS:
            raise ValueError(f"joints: expected 1 to {MAX_JOINTS} joints, got {n}")
        if set(self.joints) - {"R", "P"}:
            raise ValueError(f"joints: expected letters R and P only, got {self.joints!r}")
        object.__setattr__(self, "shape", _as_array(self.shape, (n + 1, 6), "shape"))
        object.__setattr__(self, "theta0", _as_array(self.theta0, (n,), "theta0"))
        object.__setattr__(self, "k", _as_array(self.k, (n,), "k"))
        poly = np.asarray(self.poly, dtype=float)
        if poly.size == 0:
            poly = np.zeros((n, 0))
        object.__setattr__(self, "poly", _as_array(poly, (n, poly.shape[-1]), "poly"))
        if self.length_unit not in LENGTH_UNITS:
            raise ValueError(f"length_unit: expected one of {sorted(LENGTH_UNITS)}")
        if self.angle_unit not in ANGLE_UNITS:
            raise ValueError(f"angle_unit: expected one of {sorted(ANGLE_UNITS)}")
        names = [s.name for s in self.sites]
        if len(set(names)) != len(names):
            raise ValueError("sites: names must be unique")
        for s in self.sites:
            if not 1 <= s.link <= n + 1:
                raise ValueError(f"site {s.name!r}: link must be a slot 1..{n + 1}, got {s.link}")
        if 3 * sum(s.estimate for s in self.sites) > MAX_SITE_PARAMETERS:
            raise ValueError(f"sites: at most {MAX_SITE_PARAMETERS // 3} sites can be estimated")
        object.__setattr__(self, "sites", tuple(self.sites))
        if self.chain is not None and len(self.chain.joints) != n:
            raise ValueError(f"chain: names {len(self.chain.joints)} joints, the model has {n}")
        object.__setattr__(self, "masses", tuple(self.masses))
        object.__setattr__(self, "compliance", tuple(self.compliance))
        slots = [b.slot for b in self.masses]
        if len(set(slots)) != len(slots) or not all(1 <= s <= n + 1 for s in slots):
            raise ValueError(f"masses: expected at most one per slot 1..{n + 1}, got slots {slots}")
        targets = [c.parameter for c in self.compliance]
        if len(set(targets)) != len(targets):
            raise ValueError("compliance: each parameter may have one compliance term")
        object.__setattr__(self, "_parameters", build_parameters(self))

    # -- structure ---------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints ``n``."""
        return len(self.joints)

    @property
    def poly_degree(self) -> int:
        """Highest power of ``V`` in the transducer model (1 when linear)."""
        return 1 + self.poly.shape[1]

    def site(self, name: str) -> Site:
        """The site called ``name``.

        Parameters
        ----------
        name : str
            Site name.

        Returns
        -------
        Site

        Raises
        ------
        KeyError
            When the model has no such site.
        """
        for s in self.sites:
            if s.name == name:
                return s
        raise KeyError(name)

    # -- parameters ---------------------------------------------------------
    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """Every scalar parameter, in the order of :meth:`vector`."""
        return self._parameters  # type: ignore[attr-defined]

    def parameter(self, key: str | int) -> Parameter:
        """Look a parameter up by name or thesis number (Table 2.1).

        Parameters
        ----------
        key : str or int
            Name (``"a2"``) or thesis number (``7``).

        Returns
        -------
        Parameter

        Raises
        ------
        KeyError
            When no parameter has that name or number.
        """
        for p in self.parameters:
            if p.name == key or p.number == key:
                return p
        raise KeyError(key)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :attr:`parameters`, in order."""
        return tuple(p.name for p in self.parameters)

    def vector(self) -> np.ndarray:
        """All parameter values in the order of :attr:`parameters`.

        Returns
        -------
        array, shape (n_params,)
            Values [SI: m, rad, SI per reading unit].
        """
        est = [s.xyz for s in self.sites if s.estimate]
        return np.concatenate(
            [
                self.shape.ravel(),
                self.theta0,
                self.k,
                np.concatenate(est) if est else np.zeros(0),
                self.poly.T.ravel(),
                np.array([c.value for c in self.compliance], dtype=float),
            ]
        )

    def with_vector(self, values: np.ndarray) -> RobotModel:
        """A copy with all parameters replaced.

        Parameters
        ----------
        values : array, shape (n_params,)
            New values [SI] in the order of :attr:`parameters`.

        Returns
        -------
        RobotModel
        """
        v = np.asarray(values, dtype=float)
        if v.shape != (len(self.parameters),):
            raise ValueError(f"expected {len(self.parameters)} values, got shape {v.shape}")
        n = self.n_joints
        i = 6 * (n + 1)
        shape = v[:i].reshape(n + 1, 6)
        theta0 = v[i : i + n]
        k = v[i + n : i + 2 * n]
        i += 2 * n
        sites = []
        for s in self.sites:
            if s.estimate:
                sites.append(replace(s, xyz=v[i : i + 3].copy()))
                i += 3
            else:
                sites.append(s)
        n_c = len(self.compliance)
        poly = v[i : len(v) - n_c].reshape(self.poly.shape[1], n).T
        terms = tuple(
            replace(c, value=float(x))
            for c, x in zip(self.compliance, v[len(v) - n_c :], strict=True)
        )
        return replace(
            self, shape=shape, theta0=theta0, k=k, poly=poly, sites=tuple(sites), compliance=terms
        )

    # -- units --------------------------------------------------------------
    @property
    def length_factor(self) -> float:
        """Metres per file length unit."""
        return LENGTH_UNITS[self.length_unit]

    @property
    def angle_factor(self) -> float:
        """Radians per file angle unit."""
        return ANGLE_UNITS[self.angle_unit]

    def unit_factors(self) -> np.ndarray:
        """SI value per file-unit value of each parameter.

        Returns
        -------
        array, shape (n_params,)
            ``length_factor`` [m per file unit] or ``angle_factor`` [rad per
            file unit] by the parameter's quantity (compliance terms: per
            newton or newton metre, which stay SI).
        """
        f = {
            Quantity.LENGTH: self.length_factor,
            Quantity.ANGLE: self.angle_factor,
            Quantity.SLOPE_LENGTH: self.length_factor,
            Quantity.SLOPE_ANGLE: self.angle_factor,
            Quantity.COMPLIANCE_LENGTH: self.length_factor,
            Quantity.COMPLIANCE_ANGLE: self.angle_factor,
        }
        return np.array([f[p.quantity] for p in self.parameters])

    def unit_labels(self) -> tuple[str, ...]:
        """Display unit of each parameter in the model file's units.

        Returns
        -------
        tuple of str, length n_params
            E.g. ``"in"``, ``"deg"``, ``"in/reading"``.
        """
        lab = {
            Quantity.LENGTH: self.length_unit,
            Quantity.ANGLE: self.angle_unit,
            Quantity.SLOPE_LENGTH: f"{self.length_unit}/reading",
            Quantity.SLOPE_ANGLE: f"{self.angle_unit}/reading",
            Quantity.COMPLIANCE_LENGTH: f"{self.length_unit}/N",
            Quantity.COMPLIANCE_ANGLE: f"{self.angle_unit}/(N m)",
        }
        return tuple(lab[p.quantity] for p in self.parameters)

    def joint_values(self, readings: np.ndarray) -> np.ndarray:
        """Joint variables from transducer readings (eq. 2.4 with polynomial terms).

        Parameters
        ----------
        readings : array, shape (N, n)
            Transducer readings ``V`` in reading units (counts, volts).

        Returns
        -------
        array, shape (N, n)
            ``theta`` [rad] for revolute, [m] for prismatic joints.
        """
        V = np.asarray(readings, dtype=float)
        theta = self.theta0 + self.k * V
        for j in range(self.poly.shape[1]):
            theta = theta + self.poly[:, j] * V ** (j + 2)
        return theta

    def readings_for(self, theta: np.ndarray) -> np.ndarray:
        """Invert eq. 2.4 for the linear transducer model (no polynomial terms).

        Parameters
        ----------
        theta : array, shape (N, n)
            Joint variables [rad] or [m].

        Returns
        -------
        array, shape (N, n)
            Readings ``(theta - theta0) / k`` in reading units.
        """
        if self.poly.shape[1] and np.any(self.poly):
            raise ValueError("readings_for: only defined for a linear transducer model")
        return (np.asarray(theta, dtype=float) - self.theta0) / self.k
