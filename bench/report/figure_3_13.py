"""Thesis Figure 3.13, honestly: the spectra of a2, b2, c2 without and with theta01.

The thesis (section 3.4) saw the magnitude of ``a2`` grow about 1000x when
the waist's zero angle ``theta01`` was decomposed too, because on its
postures ``theta01`` was "strongly redundant" with ``a2``. Whether it is
depends on the postures: the ``theta01`` column moves the end effector by
``z x r`` (``r`` from the waist axis), ``a2`` and ``b2`` by fixed vectors of
the upper-arm frame, and the two agree exactly only while the arm beyond
the upper arm keeps its shape. The project's twelve vibration postures
mirror the elbow (+-72 deg); a set of one elbow sign (the six of them with
the elbow at +72 deg) keeps it. For each set this module gives
(docs/decomposition.md):

- the condition number of the column-scaled (weighted) Jacobian of
  ``a2 b2 c2 theta01`` (the decomposition's identifiability report);
- the **share of the theta01 column explained by a2, b2**: the uncentred
  ``R^2 = 1 - |t - A c|^2 / |t|^2`` of the least-squares fit ``A c`` of the
  stacked ``theta01`` column ``t`` by the ``a2, b2`` columns ``A`` (all rows of
  the posture set, unit weights); 1 is exact redundancy, and the standard
  error of ``theta01`` grows by about ``1 / sqrt(1 - R^2)``;
- the median over the lines of ``|a2|`` with theta01 over ``|a2|`` without,
  and the same ratio of the standard errors of ``a2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.report.figures import new_figure, save_figure
from bench.vibration.session import spectrum_unit
from bench.vibration.session_decomposition import SessionDecomposition, decompose_session
from calib.kinematics.model import RobotModel

__all__ = [
    "NEAR_REDUNDANT_SHARE",
    "Figure313Case",
    "column_share",
    "figure_3_13",
    "figure_3_13_case",
    "figure_3_13_line",
    "figure_3_13_text",
    "redundancy_verdict",
]


def column_share(X: np.ndarray, target: int, others: list[int]) -> float:
    """Uncentred ``R^2`` of column ``target`` of ``X`` regressed on the columns ``others``.

    Parameters
    ----------
    X : array, shape (n_rows, n_params)
        Stacked Jacobian [m per SI unit]; the scale of each column does not matter.
    target : int
        Column explained.
    others : list of int
        Explaining columns.

    Returns
    -------
    float
        ``1 - |t - A c|^2 / |t|^2`` in [0, 1], ``c`` the least-squares coefficients.
    """
    t, A = X[:, target], X[:, others]
    c, *_ = np.linalg.lstsq(A, t, rcond=None)
    return float(1.0 - np.sum((t - A @ c) ** 2) / np.sum(t**2))


@dataclass(frozen=True, eq=False)
class Figure313Case:
    """One posture set decomposed without and with theta01.

    Attributes
    ----------
    label : str
        ``"project"`` or ``"one elbow sign"``.
    postures : tuple of int
        Static plan posture numbers.
    without, with_theta01 : SessionDecomposition
        ``a2 b2 c2`` and ``a2 b2 c2 theta01``.
    jacobian : array, shape (3 n_postures, 4)
        The stacked unweighted Jacobian of ``a2 b2 c2 theta01``.
    """

    label: str
    postures: tuple[int, ...]
    without: SessionDecomposition
    with_theta01: SessionDecomposition
    jacobian: np.ndarray

    def to_json(self) -> dict[str, Any]:
        """The case's entry of ``summary.json`` (``decomposition/figure_3_13/<key>``).

        Returns
        -------
        dict
            ``postures``, ``rank``, ``condition_number``, ``theta01_share_by_a2_b2``
            (:func:`column_share`), ``a2_magnitude_ratio_median``,
            ``a2_std_ratio_median`` (None where a2 is not identifiable with theta01).
        """
        d0, d1 = self.without.decomposition, self.with_theta01.decomposition
        i0, i1 = d0.index("a2"), d1.index("a2")
        with np.errstate(divide="ignore", invalid="ignore"):
            mag = np.abs(d1.spectra[i1]) / np.abs(d0.spectra[i0])
            std = d1.std[i1] / d0.std[i0]
        std = std[np.isfinite(std)]  # none where a2 is not identifiable with theta01
        return {
            "label": self.label,
            "postures": list(self.postures),
            "rank": int(d1.identifiability.rank),
            "condition_number": float(d1.identifiability.condition_number),
            "theta01_share_by_a2_b2": column_share(self.jacobian, 3, [0, 1]),
            "a2_magnitude_ratio_median": float(np.nanmedian(mag)),
            "a2_std_ratio_median": float(np.median(std)) if std.size else None,
        }


def figure_3_13_case(
    label: str, records, without: tuple[str, ...], with_: tuple[str, ...]
) -> Figure313Case:
    """Decompose one posture set without and with theta01.

    Parameters
    ----------
    label : str
    records : sequence of bench.vibration.session.PostureRecord
        The set's shaker tests (names include ``with_``).
    without, with_ : tuple of str
        ``("a2", "b2", "c2")`` and ``("a2", "b2", "c2", "theta01")``.

    Returns
    -------
    Figure313Case
    """
    cols = [records[0].names.index(n) for n in with_]
    X = np.concatenate([r.jacobian[:, cols] for r in records])
    return Figure313Case(
        label,
        tuple(r.posture for r in records),
        decompose_session(records, without),
        decompose_session(records, with_),
        X,
    )


def figure_3_13(case: Figure313Case, path: str | Path, model: RobotModel) -> Path:
    """Figure 3.13 of one posture set: |a2|, |b2|, |c2| without and with theta01, and |theta01|.

    Parameters
    ----------
    case : Figure313Case
    path : str or Path
        PNG file to write.
    model : RobotModel
        Gives the units (:func:`bench.vibration.session.spectrum_unit`).

    Returns
    -------
    Path
        ``path``.
    """
    d0, d1 = case.without.decomposition, case.with_theta01.decomposition
    f = case.without.freq_hz
    info = case.to_json()
    fig = new_figure((7, 8))
    axes = fig.subplots(4, 1, sharex=True)
    for ax, n in zip(axes, ("a2", "b2", "c2", "theta01"), strict=True):
        if n in d0.names:
            ax.semilogy(f, np.abs(d0.spectrum(n)), "C0", lw=0.9, label="a2 b2 c2")
        ax.semilogy(f, np.abs(d1.spectrum(n)), "C1", lw=0.9, label="with theta01")
        ax.set_ylabel(f"|{n}| [{spectrum_unit(model, n)}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title(
        f"{case.label} postures {', '.join(map(str, case.postures))}:\n"
        f"condition number {info['condition_number']:.3g}, theta01 column explained "
        f"by a2, b2: R^2 = {info['theta01_share_by_a2_b2']:.4f}",
        fontsize=9,
    )
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("frequency [Hz]")
    return save_figure(fig, path)


def redundancy_verdict(rank: int, n_params: int, share: float) -> str:
    """What the numbers say about theta01 and a2, b2: redundant, nearly so, or correlated.

    Parameters
    ----------
    rank : int
        Rank of the selection ``a2 b2 c2 theta01``.
    n_params : int
        Its size (4).
    share : float
        :func:`column_share` of the theta01 column by a2, b2.

    Returns
    -------
    str
        ``"exactly redundant"`` (rank deficient), ``"nearly redundant"`` (share
        at least :data:`NEAR_REDUNDANT_SHARE`) or ``"correlated, not redundant"``.
    """
    if rank < n_params:
        return "exactly redundant"
    if share >= NEAR_REDUNDANT_SHARE:
        return "nearly redundant"
    return "correlated, not redundant"


#: a theta01 column explained at least this much by a2, b2 is called nearly redundant
#: (its standard error then grows by 1 / sqrt(1 - share) >= 10)
NEAR_REDUNDANT_SHARE = 0.99


def figure_3_13_text(doc: Any, s: Any, figures: Any) -> None:
    """The report's Figure 3.13 paragraphs, one per posture set, from the summary's numbers.

    Parameters
    ----------
    doc : bench.report.document.Document
    s : dict
        The ``calbench-run/1`` record.
    figures : dict of str to Path
        ``fig313_<key>`` for each case of ``decomposition/figure_3_13``.
    """
    cases = s["decomposition"].get("figure_3_13", {})
    for key, c in cases.items():
        k = f"decomposition/figure_3_13/{key}"
        verdict = redundancy_verdict(c["rank"], 4, c["theta01_share_by_a2_b2"])
        postures: list[Any] = []
        for i in range(len(c["postures"])):
            postures += [", "] if i else []
            postures.append(doc.num(f"{k}/postures/{i}", "d"))
        doc.text(
            f"Figure 3.13 with the {c['label']} postures (",
            *postures,
            "): with theta01 added to a2, b2, c2 the selection has rank ",
            doc.num(f"{k}/rank", "d"),
            ", condition number ",
            doc.num(f"{k}/condition_number", ".3g"),
            "; a2 and b2 explain a share R-squared = ",
            doc.num(f"{k}/theta01_share_by_a2_b2", ".4f"),
            f" of the theta01 column: {verdict}. The median |a2| changes by a factor ",
            doc.num(f"{k}/a2_magnitude_ratio_median", ".3g"),
            *(
                [" (a2 alone is not identifiable: the minimum-norm share)"]
                if c["a2_std_ratio_median"] is None
                else [
                    " and its standard error by a factor ",
                    doc.num(f"{k}/a2_std_ratio_median", ".3g"),
                ]
            ),
            " (the thesis saw |a2| grow about a thousandfold).",
        )
        if f"fig313_{key}" in figures:
            doc.figure(figures[f"fig313_{key}"], f"Figure 3.13, {c['label']} postures")


def figure_3_13_line(cases: dict) -> str:
    """The line ``calbench run`` prints about Figure 3.13, from ``decomposition/figure_3_13``.

    Parameters
    ----------
    cases : dict
        Per posture set, :meth:`Figure313Case.to_json`.

    Returns
    -------
    str
        ``"Figure 3.13, theta01 with a2 b2 c2: project postures condition number 3.67,
        a2 b2 explain R^2 0.7425 of the theta01 column (correlated, not redundant); ..."``.
    """
    parts = [
        f"{c['label']} postures condition number {c['condition_number']:.3g}, a2 b2 explain "
        f"R^2 {c['theta01_share_by_a2_b2']:.4f} of the theta01 column "
        f"({redundancy_verdict(c['rank'], 4, c['theta01_share_by_a2_b2'])})"
        for c in cases.values()
    ]
    return "Figure 3.13, theta01 with a2 b2 c2: " + ("; ".join(parts) or "not computed")
