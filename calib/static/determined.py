"""How many parameters the data determine, against what the model's structure allows.

The A4's vertical parallel axes make 15 of its 38 parameters redundant
whatever the postures (thesis 2.3.5.3): that is the structure. Data can
determine fewer still: one or two postures, twelve identical ones, points
of weight zero. Then the fit converges, to a model that reproduces the
calibration points and nothing else (a held-out error of 0.67 in where the
full data give 0.0018 in). :func:`determination` compares the rank the data
give with the rank of the same candidates, sites, measured quantities and
weighting form at generic postures (a seeded random draw of joint values:
revolute joints over a full turn, prismatic ones over the data's stroke),
and says which parameters are fixed at their initial values and why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.static.fitting import OVERFLOW
from calib.static.identifiability import IdentifiabilityReport, analyze
from calib.static.measurements import MeasurementSet
from calib.static.residuals import Problem

__all__ = ["Determination", "FixedGroup", "determination", "structural_report"]

#: postures of the generic draw (per candidate parameter, at least this many in all)
GENERIC_POSTURES = 40


@dataclass(frozen=True)
class FixedGroup:
    """Parameters left at their initial values, with the reason.

    Attributes
    ----------
    names : tuple of str
        The fixed parameters.
    reason : str
        Why, in words.
    structural : bool
        True when no postures could determine them (the model's structure),
        False when these data fail to (other postures would).
    """

    names: tuple[str, ...]
    reason: str
    structural: bool


@dataclass(frozen=True)
class Determination:
    """What the data determine, against the model and its structure.

    Attributes
    ----------
    n_model : int
        Parameters of the model.
    n_candidates : int
        Parameters offered to the identification.
    rank : int
        Directions the data determine among the candidates.
    structural_rank : int or None
        The same at generic postures (None when it cannot be computed).
    estimated : int
        Parameters estimated.
    fixed : tuple of FixedGroup
        Parameters held at their initial values and why.
    """

    n_model: int
    n_candidates: int
    rank: int
    structural_rank: int | None
    estimated: int
    fixed: tuple[FixedGroup, ...]

    @property
    def deficient(self) -> bool:
        """True when the data determine fewer directions than the structure allows."""
        return self.structural_rank is not None and self.rank < self.structural_rank

    def warning(self) -> str | None:
        """The deficiency in one sentence, or None.

        Returns
        -------
        str or None
        """
        if not self.deficient:
            return None
        n_fixed = sum(len(g.names) for g in self.fixed)
        return (
            f"the data determine only {self.rank} of the {self.structural_rank} parameter "
            f"directions that the model's structure allows at well-spread postures "
            f"({self.n_model} parameters): too few, too similar or zero-weight postures; "
            f"{n_fixed} parameters are fixed at their initial values, some of which other "
            "postures would determine (see 'determined' in the result)"
        )

    def to_json(self) -> dict:
        """Plain values for RESULT.json.

        Returns
        -------
        dict
        """
        return {
            "model_parameters": self.n_model,
            "candidates": self.n_candidates,
            "rank": self.rank,
            "structural_rank": self.structural_rank,
            "estimated": self.estimated,
            "deficient": self.deficient,
            "fixed": [
                {"names": list(g.names), "reason": g.reason, "structural": g.structural}
                for g in self.fixed
            ],
        }


def _generic_readings(problem: Problem, n: int) -> np.ndarray | None:
    """Readings of ``n`` seeded random postures, or None when they cannot be made."""
    model = problem.model
    rng = np.random.default_rng(0)
    theta_data = model.joint_values(problem.data.readings)
    theta = np.empty((n, model.n_joints))
    for j, kind in enumerate(model.joints):
        if kind == "R":
            theta[:, j] = rng.uniform(-np.pi, np.pi, n)
        else:
            lo, hi = float(theta_data[:, j].min()), float(theta_data[:, j].max())
            half = max(hi - lo, 0.1, abs(hi)) / 2
            theta[:, j] = rng.uniform((lo + hi) / 2 - half, (lo + hi) / 2 + half, n)
    with np.errstate(all="ignore"):
        V = (theta - model.theta0) / model.k
    return V if np.all(np.isfinite(V)) else None


#: structural reports by (model values and structure, sites, residual options, rtol):
#: they do not depend on the measured values, and a campaign asks for the same ones
_CACHE: dict[tuple, IdentifiabilityReport | None] = {}
_CACHE_SIZE = 64


def _key(problem: Problem, rtol: float) -> tuple:
    sites = tuple((s, p, a) for s, (p, a) in _measured(problem.data).items())
    m = problem.model
    return (
        m.joints,
        m.vector().tobytes(),
        tuple((s.name, s.link, np.asarray(s.xyz).tobytes()) for s in m.sites),
        sites,
        problem.estimate,
        problem.use_position,
        problem.use_attitude,
        problem.attitude_form,
        problem.attitude_weight,
        rtol,
    )


def _measured(d: MeasurementSet) -> dict[str, tuple[bool, bool]]:
    """Whether each site (in order of appearance) has a position and an attitude anywhere."""
    pos, att = d.has_position, d.has_attitude
    order = list(dict.fromkeys(d.site))
    if pos.all() and not att.any():  # the usual file, at C speed
        return dict.fromkeys(order, (True, False))
    site = np.array(d.site, dtype=object)
    return {s: (bool(pos[site == s].any()), bool(att[site == s].any())) for s in order}


def structural_report(problem: Problem, rtol: float) -> IdentifiabilityReport | None:
    """Identifiability of ``problem``'s estimated parameters at generic postures.

    The same model, sites, measured quantities, attitude form and weight as
    ``problem``, unit point weights, :data:`GENERIC_POSTURES` postures (or
    more: at least twice the number of candidates).

    Parameters
    ----------
    problem : Problem
        Its ``estimate`` are the candidates.
    rtol : float
        Relative singular-value threshold.

    Returns
    -------
    IdentifiabilityReport or None
        None when generic readings cannot be formed (a zero transducer slope).
    """
    key = _key(problem, rtol)
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _structural_report(problem, rtol)
    return _CACHE[key]


def _structural_report(problem: Problem, rtol: float) -> IdentifiabilityReport | None:
    model, data = problem.model, problem.data
    n = max(GENERIC_POSTURES, 2 * len(problem.estimate))
    V = _generic_readings(problem, n)
    if V is None:
        return None
    measured = _measured(data)
    sites = list(measured)
    has_p = {s: p for s, (p, _a) in measured.items()}
    has_a = {s: a for s, (_p, a) in measured.items()}
    k = len(sites)
    pos = np.array([np.zeros(3) if has_p[s] else np.full(3, np.nan) for s in sites] * n)
    att = np.array([np.zeros(3) if has_a[s] else np.full(3, np.nan) for s in sites] * n)
    generic = MeasurementSet(
        tuple(str(q) for q in range(n) for _ in range(k)),
        tuple(sites) * n,
        np.repeat(V, k, axis=0),
        pos,
        attitude=att,
    )
    gp = Problem(
        model,
        generic,
        problem.estimate,
        problem.use_position,
        problem.use_attitude,
        problem.attitude_form,
        problem.attitude_weight,
    )
    X = gp.jacobian(gp.initial())
    X = X * np.sqrt(gp.row_weights)[:, None]
    if not (np.all(np.isfinite(X)) and np.max(np.abs(X), initial=0.0) < OVERFLOW):
        return None  # a model value far out of scale: the fit itself reports it
    names = tuple(model.parameters[i].name for i in problem.estimate)
    return analyze(X, names, unit_factors=model.unit_factors()[list(problem.estimate)], rtol=rtol)


def determination(
    problem: Problem,
    data_report: IdentifiabilityReport,
    chosen: tuple[int, ...],
    rtol: float,
) -> Determination:
    """Compare what the data determine among the candidates with the structure.

    Parameters
    ----------
    problem : Problem
        The candidates' problem (``estimate`` = candidates).
    data_report : IdentifiabilityReport
        Identifiability of the candidates on the data (the same columns).
    chosen : tuple of int
        Parameters estimated (indices into ``model.parameters``).
    rtol : float
        Relative singular-value threshold.

    Returns
    -------
    Determination
    """
    model = problem.model
    cand = problem.estimate
    generic = structural_report(problem, rtol)
    names = {i: model.parameters[i].name for i in range(len(model.parameters))}
    fixed: list[FixedGroup] = []
    outside = tuple(names[i] for i in range(len(names)) if i not in set(cand))
    if outside:
        fixed.append(FixedGroup(outside, "not selected for estimation (params)", False))
    struct_redundant = set()
    if generic is not None:
        for g in generic.groups:
            struct_redundant |= set(g.names)
    chosen_set = set(chosen)
    for g in data_report.groups:
        dropped = tuple(n for n in g.names if model.parameter(n).index not in chosen_set)
        if not dropped:
            continue
        structural = generic is not None and all(n in struct_redundant for n in dropped)
        why = "redundant in the model's structure" if structural else "not separated by these data"
        fixed.append(FixedGroup(dropped, f"{why}: {g.describe()}", structural))
    return Determination(
        n_model=len(model.parameters),
        n_candidates=len(cand),
        rank=data_report.rank,
        structural_rank=None if generic is None else generic.rank,
        estimated=len(chosen),
        fixed=tuple(fixed),
    )
