"""The stacked decomposition of a vibration session and what is read from it.

:func:`decompose_session` stacks the :class:`bench.vibration.session.PostureRecord`
of a session and decomposes them into the spectra of the selected parameters
(:func:`calib.vibration.decompose.decompose`, thesis eqs. 3.2-3.3), with standard
errors from the FRFs' measured noise (docs/decomposition.md);
:func:`parameter_spectra` turns the result into history records and
:func:`agreement` compares it with the truth the records carry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bench.vibration.session import spectrum_unit
from calib.history import ParameterSpectrum
from calib.kinematics.model import RobotModel
from calib.vibration.decompose import Decomposition, decompose
from calib.vibration.noise import z_rms_range
from calib.vibration.postures import WeightedTruth, matrix_weighted_truth, stack_postures

if TYPE_CHECKING:
    from bench.vibration.session import PostureRecord

__all__ = ["SessionDecomposition", "agreement", "decompose_session", "parameter_spectra"]


@dataclass(frozen=True, eq=False)
class SessionDecomposition:
    """The stacked decomposition of one session.

    Attributes
    ----------
    freq_hz : array, shape (n_lines,)
    decomposition : Decomposition
        Parameter spectra [SI unit / N] with standard errors.
    truth : WeightedTruth or None
        The matrix-weighted true spectra (when the records carry the truth).
    coherence : array, shape (n_lines,)
        Median coherence over the stacked rows at each line.
    gravity_tilt : bool
        Whether the accelerometer's gravity-tilt term was in the Jacobian.
    """

    freq_hz: np.ndarray
    decomposition: Decomposition
    truth: WeightedTruth | None
    coherence: np.ndarray
    gravity_tilt: bool = False

    @property
    def names(self) -> tuple[str, ...]:
        """The decomposed parameters."""
        return self.decomposition.names


def decompose_session(
    records: Sequence[PostureRecord],
    names: tuple[str, ...],
    *,
    measured_noise: bool = True,
    gravity_tilt: bool = False,
    rtol: float = 1e-8,
    static_covariance: np.ndarray | None = None,
    static_per_posture: bool = False,
) -> SessionDecomposition:
    """Stack the postures' world receptances and decompose them into ``names``.

    Parameters
    ----------
    records : sequence of PostureRecord
        From :func:`vibration_session`, on a common frequency grid, each with
        ``receptance`` and ``jacobian`` (and ``truth`` for the weighted truth).
    names : tuple of str
        A subset of the records' ``names``.
    measured_noise : bool
        Standard errors from the FRFs' own noise covariance (the scatter over
        realizations, :meth:`PostureRecord.world_noise`), when every record
        has one; False: from the residual scatter, which also counts the
        posture-to-posture variation of the truth (docs/decomposition.md).
    gravity_tilt : bool
        Decompose with the accelerometer's gravity-tilt term
        (:attr:`PostureRecord.tilt`, per-line Jacobians) when every record has
        one (the complete decomposition of ``calbench run``); False: the
        position Jacobian alone (thesis eq. 3.2, as the a2 b2 c2, Figure 3.13
        and wear decompositions keep it).
    rtol : float
        Relative singular-value threshold of the rank (:func:`decompose`).
    static_covariance : array, shape (k, k), optional
        The posterior covariance of the static model's uncertain parameters
        (:func:`calib.vibration.static_errors.static_posterior`): with the
        records' ``static_jacobian`` (and ``static_tilt``) the standard errors
        count it (errors in variables, docs/decomposition.md).
    static_per_posture : bool
        The static term's ``G`` from each posture's own true vibration (the
        records' ``truth``: a lab's knowledge, for validation) instead of the
        estimate: the first-order error about the matrix-weighted truth when
        the truth differs from posture to posture (docs/decomposition.md).

    Returns
    -------
    SessionDecomposition
    """
    cols = [records[0].names.index(n) for n in names]
    Js = [r.jacobian[:, cols] for r in records]
    Ws = [r.weights for r in records]
    X, Y, W = stack_postures(Js, [r.receptance for r in records], Ws)
    noise = dof = None
    if measured_noise and all(r.noise is not None and r.rotation is not None for r in records):
        blocks = [r.world_noise() for r in records]
        noise = np.stack([b[0] for b in blocks])
        dof = np.array([b[1] for b in blocks], dtype=float)
    tilts = None
    if gravity_tilt and all(r.tilt is not None for r in records):
        tilts = [r.tilt[:, cols] for r in records]
    structure = None  # identifiability from the rigid geometry (docs/decomposition.md)
    if all(r.structure is not None for r in records):
        structure = np.concatenate([r.structure[:, cols] for r in records])
    f = records[0].freq_hz
    static: dict = {}
    if static_covariance is not None:
        if any(r.static_jacobian is None for r in records):
            raise ValueError("static_covariance: every record needs its static_jacobian")
        static["static_jacobian"] = np.concatenate([r.static_jacobian[:, cols] for r in records])
        static["static_covariance"] = static_covariance
        if tilts is not None:
            static["static_tilt"] = np.concatenate([r.static_tilt[:, cols] for r in records])
        if static_per_posture:
            static["static_spectra"] = np.concatenate(
                [np.broadcast_to(r.truth[cols], (3, *r.truth[cols].shape)) for r in records]
            )
    dec = decompose(
        X,
        Y,
        weights=W,
        names=names,
        noise=noise,
        noise_dof=dof,
        tilt=None if tilts is None else np.concatenate(tilts),
        freq_hz=f,
        rtol=rtol,
        structure=structure,
        **static,
    )
    truth = None
    if all(r.truth is not None for r in records):
        truth = matrix_weighted_truth(
            Js, [r.truth[cols] for r in records], Ws, tilts=tilts, freq_hz=f, rtol=rtol
        )
    coh = np.median(np.concatenate([r.coherence for r in records]), axis=0)
    return SessionDecomposition(records[0].freq_hz, dec, truth, coh, tilts is not None)


def parameter_spectra(session: SessionDecomposition, model: RobotModel) -> list[ParameterSpectrum]:
    """The session's spectra as history-store records, on the lines that have a std.

    Parameters
    ----------
    session : SessionDecomposition
    model : RobotModel
        Gives each parameter's quantity, hence its unit (:func:`spectrum_unit`).

    Returns
    -------
    list of ParameterSpectrum
        One per parameter with at least one testable line: the lines where
        the estimate and its standard error are finite and the std > 0 (a
        line without a standard error cannot be tested, so it is not recorded).
    """
    dec, out = session.decomposition, []
    for n in dec.names:
        v, sd = dec.spectrum(n), dec.std[dec.index(n)]
        ok = np.isfinite(v) & np.isfinite(sd) & (sd > 0)
        if ok.any():
            out.append(
                ParameterSpectrum(n, session.freq_hz[ok], v[ok], sd[ok], spectrum_unit(model, n))
            )
    return out


def agreement(session: SessionDecomposition, names: Sequence[str]) -> dict[str, dict]:
    """Error of each spectrum against its truth on the coherent, well-determined lines.

    Lines: median coherence over the stacked rows above 0.9 and the truth above
    three standard errors (elsewhere an estimate is noise around a tiny truth and
    its dB error says nothing). ``z_rms`` (the rms of ``|estimate - truth| /
    std`` over all coherent lines, ~1 for a correct estimator) and ``z_lines``
    (how many lines it is over).

    Parameters
    ----------
    session : SessionDecomposition
        With a truth.
    names : sequence of str

    Returns
    -------
    dict
        Per parameter: ``median_abs_db``, ``p95_abs_db``, ``median_abs_phase_deg``
        (None without lines), ``lines``, ``z_rms``, ``z_lines`` and
        ``z_rms_honest_range`` (:func:`calib.vibration.noise.z_rms_range` of
        the lines' :attr:`~calib.vibration.decompose.Decomposition.std_dof`;
        None where it is undefined: a line with 2 degrees of freedom or fewer),
        ``z_dof_min`` and ``z_dof_max`` (the extremes of those, inf with known noise).
    """
    dec, truth = session.decomposition, session.truth
    out = {}
    ok = session.coherence > 0.9
    for n in names:
        i = dec.index(n)
        est, tru, std = dec.spectra[i], truth.spectra[i], dec.std[i]
        sig = ok & (np.abs(tru) > 3 * std)
        db = 20 * np.log10(np.abs(est[sig]) / np.abs(tru[sig]))
        ph = np.degrees(np.angle(est[sig] / tru[sig]))
        z = np.abs((est[ok] - tru[ok]) / std[ok])
        lo, hi = z_rms_range(dec.std_dof[i][ok])
        out[n] = {
            "median_abs_db": float(np.median(np.abs(db))) if db.size else None,
            "p95_abs_db": float(np.percentile(np.abs(db), 95)) if db.size else None,
            "median_abs_phase_deg": float(np.median(np.abs(ph))) if ph.size else None,
            "lines": int(sig.sum()),
            "z_rms": float(np.sqrt(np.mean(z**2))) if z.size else None,
            "z_lines": int(z.size),
            "z_rms_honest_range": [lo, hi] if np.isfinite(lo) and np.isfinite(hi) else None,
            "z_dof_min": float(np.min(dec.std_dof[i][ok])) if z.size else None,
            "z_dof_max": float(np.max(dec.std_dof[i][ok])) if z.size else None,
        }
    return out
