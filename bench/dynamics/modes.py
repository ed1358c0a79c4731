"""Modes of the compliant robot: natural frequencies, damping ratios, shapes and energies.

:func:`modes` works either from the discrete poles of a :class:`~bench.dynamics.linear.LinearModel`
(``s = log(z) / dt``: what the simulation does, integrator included) or from
the continuous model ``M q'' + C q' + K q = 0`` of :func:`~bench.dynamics.linear.mck`.
Each mode's strain energy is split over the model's elastic elements, so a
mode can be named by the compliance (and the calib parameter) that dominates it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from .linear import LinearModel, elastic_elements, mck
from .spec import equilibrium_keyframe

__all__ = ["Modes", "modes"]


@dataclass(frozen=True, eq=False)
class Modes:
    """Oscillatory modes, sorted by natural frequency.

    Attributes
    ----------
    freq_hz : array, shape (n,)
        Natural frequencies ``|s| / 2 pi`` [Hz].
    damping_ratio : array, shape (n,)
        ``-Re(s) / |s|`` [-].
    poles : array, shape (n,), complex
        Continuous-time poles ``s`` (upper half plane) [1/s].
    shapes : array, shape (nv, n), complex
        Mode shapes in generalized coordinates, ``phi^H M phi = 1``, the
        largest mass-weighted component real and positive.
    dof_names : tuple of str
        Joint name of each dof.
    element_names, element_parameters : tuple of str
        Elastic elements (joint springs, servos, tendons) and the calib
        parameter each one changes (compliant joints: their parameter;
        servos: ``theta0<i>``).
    strain_fraction : array, shape (n_elements, n)
        Share of each element in the modal strain energy ``k |row . phi|^2``.
    kinetic_fraction : array, shape (nv, n)
        Share of each dof in the modal kinetic energy ``Re(conj(phi_j) (M phi)_j)``.
    site_names : tuple of str
        Sites of :attr:`site_shapes`.
    site_shapes : array, shape (n_sites, 3, n), complex
        Translation of each site in the world frame per unit modal coordinate [m].
    method : str
        ``"transitionFD"`` (discrete poles, ``log(z) / dt``) or ``"mck"``.
    """

    freq_hz: np.ndarray
    damping_ratio: np.ndarray
    poles: np.ndarray
    shapes: np.ndarray
    dof_names: tuple[str, ...]
    element_names: tuple[str, ...]
    element_parameters: tuple[str, ...]
    strain_fraction: np.ndarray
    kinetic_fraction: np.ndarray
    site_names: tuple[str, ...]
    site_shapes: np.ndarray
    method: str

    def dominant(self, i: int) -> str:
        """Name of the element with the largest share of mode ``i``'s strain energy.

        Parameters
        ----------
        i : int
            Mode index (0 = lowest frequency).

        Returns
        -------
        str
        """
        return self.element_names[int(np.argmax(self.strain_fraction[:, i]))]

    def fraction(self, element: str, i: int) -> float:
        """Share of ``element`` in the strain energy of mode ``i``.

        Parameters
        ----------
        element : str
            Element name (:attr:`element_names`).
        i : int
            Mode index.

        Returns
        -------
        float
            In [0, 1].
        """
        return float(self.strain_fraction[self.element_names.index(element), i])

    def table(self, n: int | None = None, top: int = 3) -> str:
        """Plain-text table: frequency, damping, the ``top`` elements by strain energy.

        Parameters
        ----------
        n : int, optional
            Number of modes (default all).
        top : int
            Elements listed per mode.

        Returns
        -------
        str
            One header line and one line per mode.
        """
        n = len(self.freq_hz) if n is None else min(n, len(self.freq_hz))
        lines = ["mode  f [Hz]  zeta [%]  strain energy"]
        for i in range(n):
            order = np.argsort(self.strain_fraction[:, i])[::-1][:top]
            parts = ", ".join(
                f"{self.element_names[e]} ({self.element_parameters[e] or '-'}) "
                f"{100 * self.strain_fraction[e, i]:.0f} %"
                for e in order
            )
            lines.append(
                f"{i + 1:4d} {self.freq_hz[i]:7.2f} {100 * self.damping_ratio[i]:8.2f}  {parts}"
            )
        return "\n".join(lines)


def _first_order_modes(M, C, K):
    """Eigenpairs of ``[[0, I], [-M^-1 K, -M^-1 C]]``: poles (upper half plane) and shapes."""
    nv = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nv, nv)), np.eye(nv)], [-Minv @ K, -Minv @ C]])
    s, X = np.linalg.eig(A)
    return s, X[:nv]


def modes(
    source: LinearModel | mujoco.MjModel,
    *,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    sites: Sequence[str] = (),
    eps: float = 1e-6,
) -> Modes:
    """Natural frequencies, damping ratios and mode shapes.

    Parameters
    ----------
    source : LinearModel or mujoco.MjModel
        A :class:`~bench.dynamics.linear.LinearModel`: the poles of the discrete
        model, ``s = log(z) / dt`` (what the simulation does, integrator
        included). An ``MjModel``: the continuous model of
        :func:`~bench.dynamics.linear.mck` about ``qpos``, ``ctrl``.
    qpos : array, shape (nq,), optional
        ``MjModel`` source: positions [rad] or [m]; default the keyframe
        ``"equilibrium"``. Ignored for a ``LinearModel`` (its own state).
    ctrl : array, shape (nu,), optional
        ``MjModel`` source: controls; default that keyframe's.
    sites : sequence of str
        Sites whose translational mode shapes are wanted (``mj_jacSite``).
    eps : float
        Finite-difference step of the gravity stiffness (``MjModel`` source).

    Returns
    -------
    Modes
        Oscillatory modes only (real poles, and for the discrete model
        negative real ``z``, are left out).
    """
    if isinstance(source, LinearModel):
        mj_model, qpos, ctrl = source.mj_model, source.qpos, source.ctrl
        z, X = np.linalg.eig(source.A)
        s = np.log(z.astype(complex)) / source.dt
        shapes = X[: mj_model.nv]
        method = "transitionFD"
    else:
        mj_model = source
        if qpos is None or ctrl is None:
            kq, kc = equilibrium_keyframe(mj_model)
            qpos = kq if qpos is None else qpos
            ctrl = kc if ctrl is None else ctrl
        M, C, K = mck(mj_model, qpos, ctrl, eps=eps)
        s, shapes = _first_order_modes(M, C, K)
        method = "mck"
    keep = s.imag > 1e-9 * np.abs(s)
    if method == "transitionFD":  # a negative real z is no oscillation: it sits at Nyquist
        keep &= s.imag < (1 - 1e-9) * np.pi / source.dt
    s, shapes = s[keep], shapes[:, keep]
    order = np.argsort(np.abs(s))
    s, shapes = s[order], shapes[:, order]

    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    # normalize: phi^H M phi = 1, largest mass-weighted component real positive
    mass = np.real(np.einsum("in,ij,jn->n", shapes.conj(), M, shapes))
    shapes = shapes / np.sqrt(mass)
    big = np.argmax(np.abs(shapes) * np.sqrt(np.diag(M))[:, None], axis=0)
    phase = shapes[big, np.arange(shapes.shape[1])]
    shapes = shapes * (np.abs(phase) / phase)

    elements = elastic_elements(mj_model, d)
    rows = np.array([e[2] for e in elements]).reshape(len(elements), mj_model.nv)
    k = np.array([e[3] for e in elements])
    strain = k[:, None] * np.abs(rows @ shapes) ** 2
    strain /= np.maximum(strain.sum(axis=0, keepdims=True), 1e-300)
    kinetic = np.real(shapes.conj() * (M @ shapes))
    kinetic /= kinetic.sum(axis=0, keepdims=True)

    site_shapes = np.zeros((len(sites), 3, shapes.shape[1]), dtype=complex)
    jacp = np.zeros((3, mj_model.nv))
    for i, name in enumerate(sites):
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid < 0:
            raise ValueError(f"model has no site {name!r}")
        mujoco.mj_jacSite(mj_model, d, jacp, None, sid)
        site_shapes[i] = jacp @ shapes
    dof_names = tuple(
        mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, mj_model.dof_jntid[i]) or ""
        for i in range(mj_model.nv)
    )
    return Modes(
        freq_hz=np.abs(s) / (2 * np.pi),
        damping_ratio=-s.real / np.abs(s),
        poles=s,
        shapes=shapes,
        dof_names=dof_names,
        element_names=tuple(e[0] for e in elements),
        element_parameters=tuple(e[1] for e in elements),
        strain_fraction=strain,
        kinetic_fraction=kinetic,
        site_names=tuple(sites),
        site_shapes=site_shapes,
        method=method,
    )
