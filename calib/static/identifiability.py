"""Identifiability of kinematic parameters from the column-scaled Jacobian.

Redundant parameters were the thesis' central difficulty (sections 2.3.5.3
and 2.4, Appendix C): columns of ``[X]`` that are (combinations of) other
columns make ``[X]^T [X]`` singular, and the redundant estimates "wander".
This module decides which parameters are identifiable, from the Jacobian
with every column scaled to unit norm, so that the verdict does not depend
on the units (``X D^-1`` with ``D = diag(|X_j|)`` is unchanged when a
parameter's unit changes).

- numerical rank: singular values of ``X D^-1`` above ``rtol * s_max``;
- null space ``N``; parameter ``j`` is identifiable when ``(N N^T)_jj ~ 0``;
- redundant groups: connected components of the support of ``N N^T`` (a
  basis-independent projector), each with the linear combinations of its
  members that the data do determine (the annihilator of its null space);
- a base set (a maximal identifiable subset) by QR with column pivoting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.static.linalg import ScaledSVD, euclidean_column_norms, scaled_triangular_factor

__all__ = ["IdentifiabilityReport", "RedundantGroup", "analyze", "format_combination"]

#: entries of the null-space projector below this count as zero
PROJECTOR_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class RedundantGroup:
    """A set of parameters that can trade off against each other.

    Attributes
    ----------
    names : tuple of str
        Members of the group.
    null_dimension : int
        Number of independent directions the data cannot see.
    combinations : array, shape (n_comb, len(names))
        Identifiable linear combinations of the members, coefficients on the
        parameters in the model file's units, in reduced row-echelon form.
        Empty when none of their combinations is identifiable.
    no_effect : bool
        True for a single parameter that does not change any measured value.
    """

    names: tuple[str, ...]
    null_dimension: int
    combinations: np.ndarray
    no_effect: bool = False

    def describe(self) -> str:
        """The verdict in words.

        Returns
        -------
        str
            E.g. ``"c2, c3: only c2 + c3 is identifiable"``.
        """
        head = ", ".join(self.names)
        if self.no_effect:
            return f"{head}: has no effect on the measured quantities"
        if len(self.combinations) == 0:
            return f"{head}: not identifiable in any combination"
        combos = [format_combination(c, self.names) for c in self.combinations]
        if len(combos) == 1:
            return f"{head}: only {combos[0]} is identifiable"
        return f"{head}: only {len(combos)} combinations are identifiable: " + "; ".join(combos)


def format_combination(coefficients: np.ndarray, names: tuple[str, ...], digits: int = 4) -> str:
    """Write ``sum c_j p_j`` readably.

    Parameters
    ----------
    coefficients : array, shape (k,)
        ``c_j`` (terms below 1e-9 are left out).
    names : tuple of str, length k
        ``p_j``.
    digits : int
        Significant digits of the coefficients.

    Returns
    -------
    str
        E.g. ``"a2 - 0.2749 theta01"``.
    """
    terms = []
    for c, name in zip(coefficients, names, strict=True):
        if abs(c) < 1e-9:
            continue
        mag = abs(c)
        text = f"{mag:.{digits}g}"
        coef = "" if text == "1" else f"{text} "
        sign = "-" if c < 0 else "+"
        terms.append((sign, f"{coef}{name}"))
    if not terms:
        return "0"
    first_sign, first = terms[0]
    out = ("-" if first_sign == "-" else "") + first
    for sign, t in terms[1:]:
        out += f" {sign} {t}"
    return out


def _rref(A: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Reduced row-echelon form with unit pivots (small, dense)."""
    A = np.array(A, dtype=float)
    rows, cols = A.shape
    r = 0
    for c in range(cols):
        if r == rows:
            break
        piv = r + int(np.argmax(np.abs(A[r:, c])))
        if abs(A[piv, c]) <= tol * max(1.0, np.abs(A).max()):
            continue
        A[[r, piv]] = A[[piv, r]]
        A[r] /= A[r, c]
        for i in range(rows):
            if i != r:
                A[i] -= A[i, c] * A[r]
        r += 1
    A[np.abs(A) < tol] = 0.0
    return A[:r]


@dataclass(frozen=True, eq=False)
class IdentifiabilityReport:
    """What the data can and cannot determine.

    Attributes
    ----------
    names : tuple of str
        The analysed parameters, in column order.
    n_rows : int
        Residual rows (scalar measurements) behind the Jacobian.
    rank : int
        Numerical rank of the column-scaled Jacobian.
    rtol : float
        Singular values below ``rtol * s_max`` count as zero.
    singular_values : array, shape (n_params,)
        Of the column-scaled Jacobian, descending.
    column_norms : array, shape (n_params,)
        ``|X_j|`` in SI (the scaling ``D``).
    identifiable : array of bool, shape (n_params,)
        Whether each parameter is determined by the data alone.
    groups : tuple of RedundantGroup
        Groups of parameters that are redundant with each other.
    base : tuple of int
        Column indices of the chosen base set (QR with column pivoting).
    null_space : array, shape (n_params, n_params - rank)
        Orthonormal null-space basis in scaled coordinates.
    """

    names: tuple[str, ...]
    n_rows: int
    rank: int
    rtol: float
    singular_values: np.ndarray
    column_norms: np.ndarray
    identifiable: np.ndarray
    groups: tuple[RedundantGroup, ...]
    base: tuple[int, ...]
    null_space: np.ndarray

    @property
    def n_params(self) -> int:
        """Number of analysed parameters."""
        return len(self.names)

    @property
    def min_singular_value(self) -> float:
        """Smallest singular value of the identifiable part (an observability index)."""
        return float(self.singular_values[self.rank - 1]) if self.rank else 0.0

    @property
    def condition_number(self) -> float:
        """``s_max / s_rank`` of the column-scaled Jacobian's identifiable part."""
        if self.rank == 0:
            return float("inf")
        return float(self.singular_values[0] / self.singular_values[self.rank - 1])

    @property
    def redundant_groups(self) -> list[list[str]]:
        """Names of the members of each redundant group."""
        return [list(g.names) for g in self.groups]

    def base_names(self) -> tuple[str, ...]:
        """Names of the chosen base set.

        Returns
        -------
        tuple of str
        """
        return tuple(self.names[i] for i in self.base)

    def text(self) -> str:
        """The report for people (CLI and logs).

        Returns
        -------
        str
            Rank, observability and the redundant groups, several lines.
        """
        lines = [
            f"Identifiability: {self.n_params} parameters, {self.n_rows} residuals "
            "(column-scaled Jacobian, unit-independent)",
            f"  numerical rank {self.rank} of {self.n_params} (singular values below "
            f"{self.rtol:g} x s_max count as zero)",
            f"  observability: min singular value {self.min_singular_value:.4g}, "
            f"condition number {self.condition_number:.4g}",
        ]
        if self.groups:
            lines.append("  redundant groups (coefficients in the model file's units):")
            lines += [f"    {g.describe()}" for g in self.groups]
        else:
            lines.append("  no redundant parameters: every parameter is identifiable")
        return "\n".join(lines)


def analyze(
    X: np.ndarray,
    names: tuple[str, ...],
    *,
    unit_factors: np.ndarray | None = None,
    preference: np.ndarray | None = None,
    rtol: float = 1e-8,
    factor: ScaledSVD | None = None,
) -> IdentifiabilityReport:
    """Analyse a Jacobian for rank, redundancy and a base set.

    Parameters
    ----------
    X : array, shape (n_rows, n_params)
        Jacobian with respect to the parameters in SI (weighted rows).
    names : tuple of str, length n_params
        Names of the columns of ``X``, in order.
    unit_factors : array, shape (n_params,), optional
        SI value per file-unit value of each parameter; identifiable
        combinations are then written in file units.
    preference : array, shape (n_params,), optional
        Lower values are preferred for the base set when pivot candidates
        tie (within 1 %); default: column order.
    rtol : float
        Relative singular-value threshold for the numerical rank.
    factor : ScaledSVD, optional
        ``scaled_svd(X, ...)`` when the caller has it: its triangular factor is
        reused (the same numbers; a tall ``X`` is not factored again).

    Returns
    -------
    IdentifiabilityReport
    """
    X = np.asarray(X, dtype=float)
    n_rows, m = X.shape
    if len(names) != m:
        raise ValueError("names: one per Jacobian column")
    f = np.ones(m) if unit_factors is None else np.asarray(unit_factors, dtype=float)
    pref = np.arange(m) if preference is None else np.asarray(preference)
    if factor is not None and factor.X is X and factor.norms is not None:
        norms = factor.norms.copy()  # the factorization's own sums of the same squares
    else:
        norms = euclidean_column_norms(X)  # np.linalg.norm(X, axis=0), bit for bit
    # exact zeros only: comparing columns with each other would make the verdict unit-dependent
    no_effect = norms == 0.0
    D = np.where(no_effect, 1.0, norms)
    if m == 0:
        empty = np.zeros((0, 0))
        return IdentifiabilityReport(
            names, n_rows, 0, rtol, np.zeros(0), norms, np.zeros(0, bool), (), (), empty
        )
    # X^T X = R^T R: the small triangular factor carries rank, null space and
    # column pivoting of a tall Jacobian
    # scaled_svd's Xs is this one bit for bit unless a column is zero (its -0.0 stay)
    R = None
    if factor is not None and factor.Xs.shape == X.shape and not no_effect.any():
        R = factor.R if np.array_equal(factor.D, norms) else None
    if R is None:  # no factor to reuse: the scaled matrix's, block by block
        R = scaled_triangular_factor(X, D, no_effect)
    _, s, Vt = np.linalg.svd(R, full_matrices=True)
    s_full = np.zeros(m)
    s_full[: len(s)] = s
    smax = s_full[0] if s_full[0] > 0 else 1.0
    rank = int(np.sum(s_full > rtol * smax))
    N = Vt[rank:].T  # (m, m - rank)
    P = N @ N.T
    identifiable = np.diag(P) < PROJECTOR_TOL
    groups = _groups(P, N, names, D, f, identifiable, no_effect)
    base = _pivoted_base(R, rank, pref)
    return IdentifiabilityReport(
        tuple(names), n_rows, rank, rtol, s_full, norms, identifiable, groups, base, N
    )


def _groups(P, N, names, D, f, identifiable, no_effect) -> tuple[RedundantGroup, ...]:
    m = len(names)
    linked = np.abs(P) > PROJECTOR_TOL
    seen = np.zeros(m, bool)
    groups = []
    for start in range(m):
        if identifiable[start] or seen[start]:
            continue
        members, stack = [], [start]
        seen[start] = True
        while stack:
            j = stack.pop()
            members.append(j)
            for i in np.flatnonzero(linked[j] & ~seen & ~identifiable):
                seen[i] = True
                stack.append(int(i))
        members.sort()
        NG = N[members]
        U, sv, _ = np.linalg.svd(NG, full_matrices=True)
        r = int(np.sum(sv > 1e-8))
        # identifiable combinations: the annihilator of the group's null space,
        # in reduced row-echelon form on scaled coordinates (negligible terms
        # dropped there, where all parameters are comparable), then written
        # on file-unit values: s_j = D_j f_j p_j
        annihilator = (
            _rref(U[:, r:].T, tol=1e-6) if r < len(members) else np.zeros((0, len(members)))
        )
        coeffs = annihilator * (D[members] * f[members])
        for row in coeffs:
            row /= row[np.flatnonzero(row)[0]]
        combos = coeffs
        groups.append(
            RedundantGroup(
                tuple(names[i] for i in members),
                r,
                combos,
                no_effect=len(members) == 1 and bool(no_effect[members[0]]),
            )
        )
    return tuple(groups)


def _pivoted_base(Xs: np.ndarray, rank: int, pref: np.ndarray) -> tuple[int, ...]:
    """QR with column pivoting (modified Gram-Schmidt) on the scaled Jacobian.

    The pivot is the column with the largest remaining norm; candidates within
    1 % of it are ranked by ``pref`` so that exact ties (c2 and c3, alpha1 and
    theta01) resolve the same way on every machine.
    """
    R = Xs.copy()
    chosen: list[int] = []
    free = np.ones(Xs.shape[1], bool)
    for _ in range(rank):
        norms = np.where(free, np.linalg.norm(R, axis=0), -1.0)
        top = norms.max()
        candidates = np.flatnonzero(norms >= 0.99 * top)
        j = int(candidates[np.argmin(pref[candidates])])
        q = R[:, j] / norms[j]
        R -= np.outer(q, q @ R)
        R -= np.outer(q, q @ R)  # re-orthogonalize
        free[j] = False
        chosen.append(j)
    return tuple(sorted(chosen))
