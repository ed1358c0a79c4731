"""The records of a vibrational decomposition (thesis 3.3.2): parameter spectra and their errors.

:func:`calib.vibration.decompose.decompose` returns a :class:`Decomposition`;
the spectra of the identifiable combinations of each redundant group are
:class:`CombinationSpectrum` records.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.static.identifiability import IdentifiabilityReport

__all__ = ["CombinationSpectrum", "Decomposition"]


@dataclass(frozen=True, eq=False)
class CombinationSpectrum:
    """Spectrum of one identifiable combination of a redundant group.

    Attributes
    ----------
    names : tuple of str
        Members of the redundant group.
    coefficients : array, shape (len(names),)
        The :attr:`calib.static.identifiability.RedundantGroup.combinations` row: the
        combination ``sum_j c_j p_j`` on values in the model file's units
        (SI when no ``unit_factors`` were given), leading coefficient 1.
    coefficients_si : array, shape (len(names),)
        The same combination on SI values, scaled to keep the leading
        coefficient 1: ``coefficients * f_lead / f`` with ``f`` the SI value
        per file-unit value of each member.
    label : str
        The combination in words, on file-unit values (e.g. ``"a2 + 15.75 theta01"``).
    spectrum : complex array, shape (n_freq,)
        ``coefficients_si @ spectra[members]`` [SI unit of the leading member / N];
        unchanged by the choice of file units.
    std : array, shape (n_freq,)
        Its standard error (same unit), exact because the combination is
        identifiable; NaN at lines where it is not (weights vanish there) or
        where there is no residual scatter to estimate it from.
    std_dof : array, shape (n_freq,)
        Degrees of freedom of ``std``, as :attr:`Decomposition.std_dof`.
    std_noise, std_static : array, shape (n_freq,), or None
        With the static model's uncertainty (errors in variables): the
        noise's and the static model's part of ``std`` (``std^2`` is the sum
        of their squares); None without it.
    static_gain : complex array, shape (n_freq, k), or None
        The combination's row of ``G`` per line (``d spectrum = G dp``).
    """

    names: tuple[str, ...]
    coefficients: np.ndarray
    coefficients_si: np.ndarray
    label: str
    spectrum: np.ndarray
    std: np.ndarray
    std_dof: np.ndarray
    std_noise: np.ndarray | None = None
    std_static: np.ndarray | None = None
    static_gain: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Decomposition:
    """Parameter FRFs synthesized from the FRFs of the measured coordinates.

    Attributes
    ----------
    names : tuple of str, length n_params
        The decomposed parameters, in column order.
    spectra : complex array, shape (n_params, n_freq)
        Parameter spectra [SI unit of the parameter per N: m/N, rad/N]. For
        redundant parameters the minimum-norm solution in column-scaled
        coordinates: only their :attr:`combinations` mean anything.
    std : array, shape (n_params, n_freq)
        Standard error of each complex estimate, ``sqrt(E|beta_hat - beta|^2)``
        [same unit]: with ``noise`` given, ``sqrt(diag(P Sigma P^T))`` for the
        estimate ``beta = P Y`` (:mod:`calib.vibration.noise`); without it
        ``sqrt(diag((X^T W X)^+)) s_f`` with the per-line residual scale
        :attr:`scale` (:attr:`std_residual`). For circular complex noise the
        real and the imaginary part each have ``std / sqrt(2)``. NaN for
        parameters that are not identifiable (at that line) and, without
        ``noise``, where ``dof == 0``.
    residual : complex array, shape (n_rows, n_freq)
        ``spectra_in - X @ spectra`` [m/N], unweighted; NaN where the input was
        not finite (allowed only at zero weight).
    explained : array, shape (n_freq,)
        ``1 - sum w |r|^2 / sum w |y|^2``: the share of the (weighted) measured
        vibration the parameters account for; NaN where the data are zero.
    scale : array, shape (n_freq,)
        Residual scale ``s_f = sqrt(sum w |r|^2 / dof)`` [m/N x sqrt(weight)];
        estimates ``sqrt(E|e|^2)`` of the noise of a unit-weight row.
    rank : array of int, shape (n_freq,)
        Numerical rank of the weighted, column-scaled Jacobian at each line.
    dof : array of int, shape (n_freq,)
        Rows with nonzero weight minus ``rank``.
    identifiable : array of bool, shape (n_params,)
        From :attr:`identifiability` (before the solve).
    identifiability : IdentifiabilityReport
        Of the column-scaled weighted Jacobian; with weights that vary per line,
        of the Jacobian weighted by each row's mean weight over the lines (its
        normal matrix is the mean of the per-line normal matrices).
    combinations : tuple of CombinationSpectrum
        One per identifiable combination of each redundant group.
    unit_factors : array, shape (n_params,)
        SI value per file-unit value used for the combinations (ones by default).
    std_residual : array, shape (n_params, n_freq)
        The standard error from the residual scatter (what :attr:`std` is
        without ``noise``); with ``noise`` it also counts what the model cannot
        fit (e.g. the posture-to-posture variation of the truth).
    std_dof : array, shape (n_params, n_freq)
        Degrees of freedom of :attr:`std` (Welch-Satterthwaite with an
        estimated ``noise``, inf with a known one, ``dof`` without ``noise``):
        ``|z|^2`` is F(2, 2 std_dof) for a correct estimator.
    noise_ratio : array, shape (n_freq,)
        Weighted residual sum of squares over its expectation under ``noise``
        alone: ~1 when the residual is noise, > 1 by what the model cannot fit;
        NaN without ``noise``.
    std_noise : array, shape (n_params, n_freq), or None
        The noise's part of :attr:`std` (the sandwich); :attr:`std` itself
        without the static model's uncertainty.
    std_static : array, shape (n_params, n_freq), or None
        The static model's part of :attr:`std` (errors in variables,
        :mod:`calib.vibration.static_errors`): ``sqrt(diag(G Sigma_p G^H))``;
        ``std^2 = std_noise^2 + std_static^2``. None without it.
    static_gain : complex array, shape (n_freq, n_params, k), or None
        ``G`` per line: the estimate's first-order change per unit error of
        each uncertain static parameter [SI unit / N per SI unit of ``p``].
    """

    names: tuple[str, ...]
    spectra: np.ndarray
    std: np.ndarray
    residual: np.ndarray
    explained: np.ndarray
    scale: np.ndarray
    rank: np.ndarray
    dof: np.ndarray
    identifiable: np.ndarray
    identifiability: IdentifiabilityReport
    combinations: tuple[CombinationSpectrum, ...]
    unit_factors: np.ndarray
    std_residual: np.ndarray
    std_dof: np.ndarray
    noise_ratio: np.ndarray
    std_noise: np.ndarray | None = None
    std_static: np.ndarray | None = None
    static_gain: np.ndarray | None = None

    @property
    def n_params(self) -> int:
        """Number of parameters (rows of :attr:`spectra`)."""
        return len(self.names)

    @property
    def n_freq(self) -> int:
        """Number of spectral lines (columns of :attr:`spectra`)."""
        return self.spectra.shape[1]

    def index(self, name: str) -> int:
        """Row of parameter ``name`` in :attr:`spectra`.

        Parameters
        ----------
        name : str
            A parameter of :attr:`names`.

        Returns
        -------
        int
            Its row, 0 .. n_params - 1.

        Raises
        ------
        CalibInputError
            If ``name`` is not in the decomposition.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise CalibInputError(
                f"parameter {name!r}: not in the decomposition ({', '.join(self.names)})"
            ) from None

    def spectrum(self, name: str) -> np.ndarray:
        """Spectrum of one parameter.

        Parameters
        ----------
        name : str
            A parameter of :attr:`names`.

        Returns
        -------
        complex array, shape (n_freq,)
            Its row of :attr:`spectra` [SI unit of the parameter / N].
        """
        return self.spectra[self.index(name)]

    def z_scores(self, truth: np.ndarray) -> np.ndarray:
        """``(spectra - truth) / std``, complex, shape (n_params, n_freq).

        For a correct estimator and circular noise ``E|z|^2 = 1``, so the real
        and imaginary parts of ``sqrt(2) z`` are each about N(0, 1).

        Parameters
        ----------
        truth : complex array, shape (n_params, n_freq)
            True parameter spectra [SI unit / N], rows as :attr:`names`.

        Returns
        -------
        complex array, shape (n_params, n_freq)
            Dimensionless; NaN where :attr:`std` is NaN.
        """
        t = np.asarray(truth)
        if t.shape != self.spectra.shape:
            raise CalibInputError(
                f"truth: expected shape {self.spectra.shape} like the spectra, got {t.shape}"
            )
        return (self.spectra - t) / self.std
