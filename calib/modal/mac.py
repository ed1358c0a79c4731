"""Modal assurance criterion (MAC) between two sets of mode shapes."""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError

__all__ = ["mac"]


def mac(phi_a: np.ndarray, phi_b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion between two sets of (complex) mode shapes.

    ``MAC_ij = |phi_a_i^H phi_b_j|^2 / ((phi_a_i^H phi_a_i) (phi_b_j^H phi_b_j))``,
    in [0, 1], insensitive to a complex scale factor of either vector.

    Parameters
    ----------
    phi_a : array, shape (n_dof, n_a) or (n_dof,)
        Mode shapes as columns.
    phi_b : array, shape (n_dof, n_b) or (n_dof,)
        Mode shapes as columns, on the same DOFs.

    Returns
    -------
    array, shape (n_a, n_b)
        ``MAC_ij``, dimensionless, in [0, 1].
    """
    a = np.asarray(phi_a, dtype=complex)
    b = np.asarray(phi_b, dtype=complex)
    a = a[:, None] if a.ndim == 1 else a
    b = b[:, None] if b.ndim == 1 else b
    if a.ndim != 2 or b.ndim != 2 or a.shape[0] != b.shape[0] or a.shape[0] == 0:
        raise CalibInputError(
            f"phi_a, phi_b: expected shapes (n_dof, n_a) and (n_dof, n_b) with the same n_dof, "
            f"got {np.shape(phi_a)} and {np.shape(phi_b)}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise CalibInputError("phi_a, phi_b: expected finite values")
    na = np.sum(np.abs(a) ** 2, axis=0)
    nb = np.sum(np.abs(b) ** 2, axis=0)
    if np.any(na == 0) or np.any(nb == 0):
        raise CalibInputError("phi_a, phi_b: expected non-zero mode shapes")
    return np.abs(a.conj().T @ b) ** 2 / np.outer(na, nb)
