"""Measuring instruments of the lab for any arm: laser tracker, motion capture, CMA.

Each instrument reports marker positions in its own frame, the world frame of
the calibration, with independent Gaussian errors per axis whose standard
deviation is stated here:

- laser tracker (:class:`Tracker`): ``0.01 mm + 5 ppm of range`` per axis
  (the usual form of a tracker's maximum permissible error, read as one
  standard deviation), range measured from the tracker head;
- motion capture (:class:`Mocap`): 0.1 mm per axis and marker;
- CMA (:class:`CMA`): the A4 lab's coordinate measuring apparatus, 0.001 in
  per axis (thesis 2.3.5.3, :class:`bench.static.lab.CMA`).

The declared noise of an identification is the constant term, and each
calibration point carries the weight ``(sigma_0 / sigma_i)^2`` of its own
standard deviation, so the whitened residuals are unit-variance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bench.static.lab import CMA as A4CMA

__all__ = ["CMA", "INSTRUMENTS", "Instrument", "Mocap", "Tracker", "make_instrument"]


@dataclass(frozen=True)
class Instrument:
    """An instrument with per-axis noise ``sigma0 + ppm * range``.

    Attributes
    ----------
    name : str
        ``tracker``, ``mocap`` or ``cma``.
    sigma0 : float
        Constant part of the standard deviation per axis [m].
    ppm : float
        Part proportional to the distance from :attr:`head` [m per m].
    head : array, shape (3,)
        Where the instrument measures from, in its own frame [m].
    """

    name: str
    sigma0: float
    ppm: float = 0.0
    head: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def sigma(self, p: np.ndarray) -> np.ndarray:
        """Standard deviation per axis of a reading at positions ``p`` (N, 3) [m], shape (N,)."""
        p = np.atleast_2d(np.asarray(p, float))
        return self.sigma0 + self.ppm * np.linalg.norm(p - self.head, axis=1)

    def read(self, p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Readings of the true positions ``p`` (N, 3) [m], with noise, shape (N, 3)."""
        p = np.atleast_2d(np.asarray(p, float))
        return p + self.sigma(p)[:, None] * rng.standard_normal(p.shape)

    def weights(self, p: np.ndarray) -> np.ndarray:
        """Point weights ``(sigma0 / sigma(p))^2`` (declared noise ``sigma0``), shape (N,)."""
        return (self.sigma0 / self.sigma(p)) ** 2

    def record(self) -> dict:
        """The settings as a JSON-ready dict (SI)."""
        return {
            "name": self.name,
            "sigma0_m": self.sigma0,
            "ppm": self.ppm,
            "head_m": [float(x) for x in self.head],
            "model": "independent Gaussian per axis, std = sigma0 + ppm * |p - head|",
        }


def Tracker(head: np.ndarray | None = None) -> Instrument:
    """A laser tracker: 0.01 mm + 5 ppm of range per axis.

    Parameters
    ----------
    head : array, shape (3,), optional
        Tracker head in its frame [m]; default 2 m in front of the robot base
        and 0.5 m up, a usual set-up.

    Returns
    -------
    Instrument
    """
    h = np.array([2.0, 0.0, 0.5]) if head is None else np.asarray(head, float)
    return Instrument("tracker", 1e-5, 5e-6, h)


def Mocap() -> Instrument:
    """Motion capture: 0.1 mm per axis and marker.

    Returns
    -------
    Instrument
    """
    return Instrument("mocap", 1e-4)


def CMA() -> Instrument:
    """The A4 lab's CMA: its repeatability (0.001 in) per axis.

    Returns
    -------
    Instrument
    """
    return Instrument("cma", A4CMA().noise)


INSTRUMENTS = {"tracker": Tracker, "mocap": Mocap, "cma": CMA}


def make_instrument(name: str) -> Instrument:
    """The instrument called ``name`` (``tracker``, ``mocap`` or ``cma``).

    Parameters
    ----------
    name : str

    Returns
    -------
    Instrument
    """
    try:
        return INSTRUMENTS[name]()
    except KeyError:
        raise ValueError(f"instrument: one of {', '.join(INSTRUMENTS)}, got {name!r}") from None
