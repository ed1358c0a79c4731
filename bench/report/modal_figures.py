"""Figures of the modal test: the stabilization diagram and the MAC matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.report.figures import new_figure, save_figure
from calib.modal import ModalExtraction

__all__ = ["plot_mac", "plot_stabilization"]


def plot_stabilization(
    fit: ModalExtraction,
    path: str | Path,
    *,
    freq_hz: np.ndarray | None = None,
    H: np.ndarray | None = None,
    title: str = "Stabilization diagram",
) -> Path:
    """Poles over model orders, by stability class, the selected clusters marked.

    Parameters
    ----------
    fit : ModalExtraction
        The identification (its diagram, clusters and modes).
    path : str or Path
        PNG file to write.
    freq_hz : array, shape (n_freq,), optional
        Lines of ``H`` [Hz].
    H : complex array, shape (n_outputs, n_refs, n_freq) or (n_outputs, n_freq), optional
        FRFs whose sum of magnitudes is drawn behind the poles [dB].
    title : str

    Returns
    -------
    Path
        ``path``.
    """
    d = fit.diagram
    fr, z = d.frequencies_hz, d.damping_ratio
    band = (fr >= d.f_min) & (fr <= d.f_max)
    fig = new_figure((8, 5.5))
    ax = fig.subplots()
    classes = [
        (band & ~d.stable_freq, "o", "0.7", "new or unstable pole", 6),
        (band & d.stable_freq & ~d.stable, "x", "tab:blue", "stable frequency", 12),
        (band & d.stable & (z > 0), "+", "tab:green", "stable f, zeta, participation", 16),
    ]
    for mask, marker, color, label, size in classes:
        ax.scatter(fr[mask], d.order[mask], s=size, marker=marker, c=color, lw=0.8, label=label)
    picked = _members(fit)
    if picked:
        idx = np.concatenate(picked)
        ax.scatter(
            fr[idx],
            d.order[idx],
            s=22,
            facecolors="none",
            edgecolors="tab:red",
            lw=0.9,
            label="cluster of a selected mode",
        )
    for f_r in fit.model.frequencies_hz:
        ax.axvline(f_r, color="tab:red", lw=0.5, alpha=0.5)
    ax.set_xlim(d.f_min, d.f_max)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("model order")
    if freq_hz is not None and H is not None:
        Hs = np.asarray(H).reshape(-1, np.shape(H)[-1])
        ax2 = ax.twinx()
        ax2.plot(freq_hz, 20 * np.log10(np.sum(np.abs(Hs), axis=0)), color="k", lw=0.6, alpha=0.5)
        ax2.set_ylabel("sum of |H| [dB re 1 (m/s^2)/N]")
    ax.set_title(f"{title}: {fit.model.n_modes} modes selected")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=4)
    return save_figure(fig, path)


def _members(fit: ModalExtraction) -> list[np.ndarray]:
    """Indices into the diagram of each selected mode's cluster (poles kept, by order)."""
    d = fit.diagram
    out = []
    for f_r, orders in zip(fit.model.frequencies_hz, fit.orders, strict=False):
        idx = []
        for n in orders:
            at = np.flatnonzero(d.order == n)
            if at.size:
                idx.append(int(at[np.argmin(np.abs(d.frequencies_hz[at] - f_r))]))
        out.append(np.array(idx, dtype=int))
    return out


def plot_mac(
    M: np.ndarray,
    identified_hz: np.ndarray,
    model_hz: np.ndarray,
    path: str | Path,
    *,
    title: str = "MAC: identified shapes against the model's",
) -> Path:
    """The MAC matrix of identified against model mode shapes, with its values.

    Parameters
    ----------
    M : array, shape (n_identified, n_model)
        MAC values in [0, 1].
    identified_hz, model_hz : arrays
        Frequencies labelling rows and columns [Hz].
    path : str or Path
        PNG file to write.
    title : str

    Returns
    -------
    Path
        ``path``.
    """
    fig = new_figure((7, 6))
    ax = fig.subplots()
    im = ax.imshow(M, vmin=0, vmax=1, cmap="viridis", origin="upper")
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            ax.text(
                j,
                i,
                f"{M[i, j]:.2f}",
                ha="center",
                va="center",
                fontsize=6,
                color="k" if M[i, j] > 0.6 else "w",
            )
    ax.set_xticks(range(len(model_hz)), [f"{f:.1f}" for f in model_hz], rotation=90, fontsize=7)
    ax.set_yticks(range(len(identified_hz)), [f"{f:.1f}" for f in identified_hz], fontsize=7)
    ax.set_xlabel("model mode [Hz]")
    ax.set_ylabel("identified mode [Hz]")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label="MAC")
    return save_figure(fig, path)
