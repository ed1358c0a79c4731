"""Change detection: each session after a baseline against it, with Bonferroni thresholds.

The statistics behind :meth:`calib.history.store.HistoryStore.flag_changes`
(thesis section 3.3.3, predictive maintenance): :func:`change_z` compares the
sessions after a baseline with the baseline's weighted mean, its variance
widened by the scatter of the baseline sessions (Birge ratio);
:func:`static_threshold` and :func:`spectrum_threshold` bound the family-wise
false-alarm rate per session; :func:`static_flags` and :func:`spectrum_flags`
turn a robot's arrays into :class:`ChangeFlag` records. No SQL here: the store
reads the arrays and hands them over.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime

import numpy as np
from scipy.special import ndtri

from calib.errors import CalibInputError

from .records import ParameterSpectrum, RobotInfo
from .schema import utc_text

__all__ = [
    "ChangeFlag",
    "baseline_count",
    "change_z",
    "spectrum_flags",
    "spectrum_threshold",
    "static_flags",
    "static_threshold",
]


@dataclass(frozen=True)
class ChangeFlag:
    """A parameter whose change exceeds what its uncertainty allows.

    Attributes
    ----------
    session_id : int
        The session tested.
    taken_at : datetime
        When its data were taken (UTC).
    parameter : str
        Parameter name.
    kind : str
        ``"static"`` or ``"spectrum"``.
    z : float
        Test statistic: ``delta / std`` (static), ``|delta| / std`` (spectrum).
    threshold : float
        Bonferroni threshold that ``|z|`` exceeded.
    freq_hz : float or None
        Line of the largest ``z`` [Hz] (spectra), None for static parameters.
    delta : float or complex
        Change from the baseline mean [unit].
    std : float
        Standard deviation of ``delta`` under no change [unit].
    unit : str
        Unit of ``delta`` and ``std``.
    """

    session_id: int
    taken_at: datetime
    parameter: str
    kind: str
    z: float
    threshold: float
    freq_hz: float | None
    delta: float | complex
    std: float
    unit: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("static", "spectrum"):
            raise ValueError(f"kind: expected 'static' or 'spectrum', got {self.kind!r}")

    def describe(self) -> str:
        """One line: when, what, by how much, how significant.

        Returns
        -------
        str
            E.g. ``2026-03-12T07:15:00.000000Z session 11: static b2 changed by
            +6.1 in (std 1.05, z 5.81, threshold 3.65)``.
        """
        at = "" if self.freq_hz is None else f" at {self.freq_hz:g} Hz"
        d = f"{self.delta:+.4g}" if self.kind == "static" else f"|{abs(self.delta):.4g}|"
        return (
            f"{utc_text(self.taken_at)} session {self.session_id}: {self.kind} {self.parameter}"
            f"{at} changed by {d} {self.unit} (std {self.std:.3g}, z {self.z:.2f}, "
            f"threshold {self.threshold:.2f})".replace("  ", " ")
        )


# -- statistics ------------------------------------------------------------------------


def change_z(
    values: np.ndarray, std: np.ndarray, *, baseline: int = 1, pool_scatter: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Change of each session after the baseline against the baseline, in std units.

    The baseline is the weighted mean ``m = sum(w x) / sum(w)``, ``w = 1 / std^2``,
    of the first ``k = baseline`` sessions, with variance ``v = v_int max(1, R^2)``:
    ``v_int = 1 / sum(w)`` from the stated stds and, for ``k > 1``, the Birge ratio
    ``R^2 = sum(w |x - m|^2) / (k - 1)`` of their scatter (expected 1 when the
    stds are right), so ``v`` is the larger of the variance from the stds and
    the one from the scatter, and a baseline that scatters more than its stds
    claim is trusted less. Then ``delta = x - m``, ``sigma = sqrt(std^2 + v)`` and
    ``z = delta / sigma`` for real values, ``|delta| / sigma`` for complex ones.

    Parameters
    ----------
    values : array, shape (n_sessions, ...)
        Real (static estimates) or complex (spectrum lines) values in time order
        [any unit]; NaN where a session has no value.
    std : array, shape (n_sessions, ...)
        Their standard deviations [unit of ``values``] (complex:
        ``sqrt(E|x - E x|^2)``); an entry that is NaN or not > 0 is not used (not
        in the baseline, not tested).
    baseline : int
        Number ``k >= 1`` of leading sessions forming the baseline.
    pool_scatter : bool
        One Birge ratio pooled over all entries (the lines of one spectrum:
        many degrees of freedom) instead of one per entry (``k - 1`` each).

    Returns
    -------
    z : array, shape (n_sessions - k, ...)
        Dimensionless, for the sessions after the baseline; NaN where not tested.
    delta : array, shape (n_sessions - k, ...)
        ``x - m`` [unit of ``values``], real or complex as ``values``.
    sigma : array, shape (n_sessions - k, ...)
        ``sqrt(std^2 + v)`` [unit of ``values``].

    Raises
    ------
    CalibInputError
        Shapes that differ, or ``baseline`` not in ``1 .. n_sessions``.
    """
    k = int(baseline)
    x = np.asarray(values)
    s = np.asarray(std, dtype=float)
    if x.shape != s.shape or x.ndim < 1:
        raise CalibInputError(f"change_z: values {x.shape} and std {s.shape} must match")
    if not 1 <= k <= len(x):
        raise CalibInputError(f"baseline: expected 1 to {len(x)} sessions, got {baseline!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(x) & np.isfinite(s) & (s > 0)
        w = np.where(ok[:k], 1.0 / np.where(ok[:k], s[:k], 1.0) ** 2, 0.0)
        xb = np.where(ok[:k], x[:k], 0.0)
        W = w.sum(axis=0)
        m = (w * xb).sum(axis=0) / W
        dof = np.maximum(ok[:k].sum(axis=0) - 1, 0)
        chi2 = np.where(dof > 0, (w * np.abs(xb - m) ** 2).sum(axis=0), 0.0)
        if pool_scatter:
            R2 = chi2.sum() / dof.sum() if dof.sum() > 0 else 1.0
        else:
            R2 = np.where(dof > 0, chi2 / np.maximum(dof, 1), 1.0)
        v = np.maximum(R2, 1.0) / W
        delta = x[k:] - m
        sigma = np.sqrt(s[k:] ** 2 + v)
        z = (np.abs(delta) if np.iscomplexobj(x) else delta) / sigma
    z = np.where(ok[k:] & (W > 0), z, np.nan)
    return z, delta, sigma


def static_threshold(n_tests: int, alpha: float) -> float:
    """Two-sided Bonferroni threshold on ``|z|`` for ``n_tests`` normal z at family rate alpha.

    ``P(max |z| > c) <= n_tests * 2 (1 - Phi(c)) = alpha`` for ``z ~ N(0, 1)``.

    Parameters
    ----------
    n_tests : int
        Number of z values tested together (>= 1).
    alpha : float
        Family-wise false-alarm rate, in (0, 1).

    Returns
    -------
    float
        ``c = Phi^-1(1 - alpha / (2 n_tests))`` (dimensionless).
    """
    return float(-ndtri(alpha / (2.0 * n_tests)))


def spectrum_threshold(n_tests: int, alpha: float) -> float:
    """Bonferroni threshold on ``|delta| / sigma`` for circular complex normal differences.

    With ``sigma^2 = E|delta|^2``, ``|delta|^2 / sigma^2`` is exponential (half a
    chi-square with 2 degrees of freedom), ``P(|delta| / sigma > c) = exp(-c^2)``,
    so ``c = sqrt(ln(n_tests / alpha))``.

    Parameters
    ----------
    n_tests : int
        Number of spectrum lines tested together (>= 1).
    alpha : float
        Family-wise false-alarm rate, in (0, 1).

    Returns
    -------
    float
        ``c`` (dimensionless).
    """
    return math.sqrt(math.log(n_tests / alpha))


def baseline_count(baseline: str | int) -> int:
    """The number of baseline sessions that ``baseline`` names.

    Parameters
    ----------
    baseline : "first" or int
        ``"first"`` (one session) or a count >= 1 (not a bool).

    Returns
    -------
    int
        ``k >= 1``.

    Raises
    ------
    CalibInputError
        Anything else.
    """
    if baseline == "first":
        return 1
    if isinstance(baseline, int | np.integer) and not isinstance(baseline, bool) and baseline > 0:
        return int(baseline)
    raise CalibInputError(f"baseline: expected 'first' or a count >= 1, got {baseline!r}")


# -- flags -----------------------------------------------------------------------------


def static_flags(
    session_ids: Sequence[int],
    taken_at: Mapping[int, datetime],
    robot: RobotInfo,
    values: np.ndarray,
    std: np.ndarray,
    *,
    baseline: int,
    alpha: float,
) -> list[ChangeFlag]:
    """Flags of the static parameters (two-sided Bonferroni per session).

    Parameters
    ----------
    session_ids : sequence of int, length n_sessions
        The sessions that have a static record, in time order.
    taken_at : mapping of int to datetime
        When each session's data were taken.
    robot : RobotInfo
        Gives the parameter names and units of the columns.
    values : array, shape (n_sessions, n_parameters)
        Estimates [each parameter's unit]; NaN where none.
    std : array, shape (n_sessions, n_parameters)
        Their standard errors [unit]; NaN where none (fixed or not identifiable).
    baseline : int
        Number ``k >= 1`` of leading sessions forming the baseline; not tested.
    alpha : float
        Family-wise false-alarm rate per session, in (0, 1).

    Returns
    -------
    list of ChangeFlag
        Kind ``"static"``, by session then model order; empty when no session
        follows the baseline.
    """
    k = baseline
    if len(session_ids) <= k:
        return []
    z, delta, sigma = change_z(values, std, baseline=k)
    flags = []
    for i, sid in enumerate(session_ids[k:]):
        n = int(np.isfinite(z[i]).sum())
        if n == 0:
            continue
        c = static_threshold(n, alpha)
        for j in np.flatnonzero(np.abs(np.nan_to_num(z[i])) > c):
            flags.append(
                ChangeFlag(
                    sid,
                    taken_at[sid],
                    robot.parameter_names[j],
                    "static",
                    float(z[i, j]),
                    c,
                    None,
                    float(delta[i, j]),
                    float(sigma[i, j]),
                    robot.parameter_units[j],
                )
            )
    return flags


def spectrum_flags(
    histories: Mapping[str, tuple[Sequence[int], Sequence[ParameterSpectrum]]],
    taken_at: Mapping[int, datetime],
    *,
    baseline: int,
    alpha: float,
) -> list[ChangeFlag]:
    """Flags of the parameter spectra: Bonferroni over all lines tested in a session.

    Each parameter spectrum has its own baseline (its first ``baseline``
    sessions) and one Birge ratio pooled over its lines; a session's threshold
    counts the lines of every spectrum tested in it; a parameter is flagged once,
    at its line of largest ``z``.

    Parameters
    ----------
    histories : mapping of str to (session ids, spectra)
        Per parameter, the sessions that have its spectrum and the spectra, in
        time order (all on the lines of the first one).
    taken_at : mapping of int to datetime
        When each session's data were taken.
    baseline : int
        Number ``k >= 1`` of leading sessions of each spectrum forming its
        baseline; not tested.
    alpha : float
        Family-wise false-alarm rate per session, in (0, 1).

    Returns
    -------
    list of ChangeFlag
        Kind ``"spectrum"``, ``freq_hz`` the line of the largest ``z`` [Hz],
        ``delta`` complex [the spectrum's unit].
    """
    k = baseline
    tested: dict[int, list] = {}
    for name, (ids, specs) in histories.items():
        if len(ids) <= k:
            continue
        z, delta, sigma = change_z(
            np.array([p.value for p in specs]),
            np.array([p.std for p in specs]),
            baseline=k,
            pool_scatter=True,
        )
        for i, sid in enumerate(ids[k:]):
            tested.setdefault(sid, []).append((name, specs[0], z[i], delta[i], sigma[i]))
    flags = []
    for sid, items in tested.items():
        n = sum(int(np.isfinite(it[2]).sum()) for it in items)
        if n == 0:
            continue
        c = spectrum_threshold(n, alpha)
        for name, sp0, zi, di, si in items:
            zz = np.nan_to_num(zi, nan=-1.0)
            j = int(np.argmax(zz))
            if zz[j] > c:
                flags.append(
                    ChangeFlag(
                        sid,
                        taken_at[sid],
                        name,
                        "spectrum",
                        float(zz[j]),
                        c,
                        float(sp0.freq_hz[j]),
                        complex(di[j]),
                        float(si[j]),
                        sp0.unit,
                    )
                )
    return flags
