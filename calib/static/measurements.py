"""Calibration measurements: one record per calibration point (posture, site).

A calibration point (thesis glossary) is a site within a posture. Each point
carries the transducer readings of its posture, the measured position of the
site and/or the measured attitude of the site's link frame (ZYX Euler angles,
eq. 2.3), and a weight. Values are SI inside; files are read and written by
:mod:`calib.io`.

Optionally the data declare the static load of each posture (docs/compliance.md):
the gravitational acceleration and an external force on the end effector, which
load the compliance terms of the model. Undeclared, they are absent (``None``)
and a model without compliance terms never looks at them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["MeasurementSet"]


@dataclass(frozen=True, eq=False)
class MeasurementSet:
    """Measured calibration points.

    Attributes
    ----------
    posture : tuple of str, length N
        Posture label of each point; points of one posture share readings.
    site : tuple of str, length N
        Site name of each point (a site of the model).
    readings : array, shape (N, n)
        Transducer readings ``V`` of the posture.
    position : array, shape (N, 3)
        Measured site position in the world frame [m]; rows of NaN where
        only the attitude was measured.
    attitude : array, shape (N, 3)
        Measured ZYX Euler angles of the site's link frame [rad]; rows of
        NaN where not measured.
    weight : array, shape (N,)
        Weight of the point in the sum of squares (eq. 2.6-2.8), >= 0.
    source : str
        File the data came from (for messages).
    lines : array of int, shape (N,)
        Line of each point in ``source`` (1 is the header), or 0.
    gravity : array, shape (N, 3), optional
        Gravitational acceleration in the world frame [m/s^2] during the
        point's posture; None: not declared (no gravity load).
    force : array, shape (N, 3), optional
        External force on the end effector in the world frame [N]; None: none.
    force_point : array, shape (N, 3), optional
        Where the force acts, in the end-effector frame (slot ``n + 1``) [m];
        None: its origin.
    """

    posture: tuple[str, ...]
    site: tuple[str, ...]
    readings: np.ndarray
    position: np.ndarray
    # None (not measured / unit weights / no file) is normalized to arrays in __post_init__
    attitude: np.ndarray = None  # type: ignore[assignment]
    weight: np.ndarray = None  # type: ignore[assignment]
    source: str = "<memory>"
    lines: np.ndarray = None  # type: ignore[assignment]
    gravity: np.ndarray | None = None
    force: np.ndarray | None = None
    force_point: np.ndarray | None = None

    def __post_init__(self) -> None:
        N = len(self.posture)
        V = np.atleast_2d(np.asarray(self.readings, dtype=float))
        if len(self.site) != N or V.shape[0] != N:
            raise ValueError("posture, site and readings must have one entry per point")
        pos = np.asarray(self.position, dtype=float).reshape(N, 3)
        att = (
            np.full((N, 3), np.nan)
            if self.attitude is None
            else np.asarray(self.attitude, dtype=float).reshape(N, 3)
        )
        w = np.ones(N) if self.weight is None else np.asarray(self.weight, dtype=float)
        lines = np.zeros(N, dtype=int) if self.lines is None else np.asarray(self.lines, int)
        if w.shape != (N,) or lines.shape != (N,):
            raise ValueError("weight and lines must have one entry per point")
        if not np.all(np.isfinite(V)):
            raise ValueError("readings must be finite")
        if np.any(~np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and >= 0")
        finite = {}
        for name, arr in (("position", pos), ("attitude", att)):
            # the usual columns at C speed: all finite, or all absent (no row to look at)
            finite[name] = bool(np.isfinite(arr).all())
            if finite[name] or np.isnan(arr).all():
                continue
            partial = np.isnan(arr).any(axis=1) & ~np.isnan(arr).all(axis=1)
            if partial.any() or np.isinf(arr).any():
                raise ValueError(f"{name}: each row must be three finite numbers or absent")
        if not (finite["position"] or finite["attitude"]) and np.any(
            np.isnan(pos).all(axis=1) & np.isnan(att).all(axis=1)
        ):
            raise ValueError("every point needs a position or an attitude")
        labels, names = _str_tuple(self.posture), _str_tuple(self.site)
        postures = _check_postures(labels, names, V)
        for name in ("gravity", "force", "force_point"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _load_rows(name, value, self.posture))
        object.__setattr__(self, "posture", labels)
        object.__setattr__(self, "site", names)
        object.__setattr__(self, "readings", V)
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "attitude", att)
        object.__setattr__(self, "weight", w)
        object.__setattr__(self, "lines", lines)
        # what postures() works out, found on the way (the same labels, codes, points)
        object.__setattr__(self, "_postures", postures)

    def __len__(self) -> int:
        return len(self.posture)

    @property
    def has_position(self) -> np.ndarray:
        """Boolean mask of points with a measured position, shape (N,)."""
        return ~np.isnan(self.position).any(axis=1)

    @property
    def has_attitude(self) -> np.ndarray:
        """Boolean mask of points with a measured attitude, shape (N,)."""
        return ~np.isnan(self.attitude).any(axis=1)

    def postures(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Unique postures in order of appearance.

        Returns
        -------
        labels : list of str, length Q
        index : array of int, shape (N,)
            Posture index of each point.
        readings : array, shape (Q, n)
        """
        known = self.__dict__.get("_postures")
        if known is not None:  # the check of the set found them (copies: callers own them)
            labels_, index_, first_ = known
            return list(labels_), index_.copy(), self.readings[first_]
        # at C speed: the labels in order of appearance, the first point of each
        labels = list(dict.fromkeys(self.posture))
        where = {p: k for k, p in enumerate(labels)}
        index = np.fromiter(map(where.__getitem__, self.posture), dtype=int, count=len(self))
        start = dict(zip(reversed(self.posture), range(len(self) - 1, -1, -1), strict=True))
        first = list(map(start.__getitem__, labels))
        return labels, index, self.readings[first]

    def subset(self, mask: np.ndarray) -> MeasurementSet:
        """The points selected by a boolean mask or index array.

        Parameters
        ----------
        mask : array of bool, shape (N,), or array of int
            Points to keep.

        Returns
        -------
        MeasurementSet
        """
        idx = np.arange(len(self))[mask]
        return replace(
            self,
            posture=tuple(self.posture[i] for i in idx),
            site=tuple(self.site[i] for i in idx),
            readings=self.readings[idx],
            position=self.position[idx],
            attitude=self.attitude[idx],
            weight=self.weight[idx],
            lines=self.lines[idx],
            gravity=None if self.gravity is None else self.gravity[idx],
            force=None if self.force is None else self.force[idx],
            force_point=None if self.force_point is None else self.force_point[idx],
        )

    def reweighted(
        self, by_site: dict[str, float] | None = None, by_posture: dict[str, float] | None = None
    ) -> MeasurementSet:
        """A copy with point weights multiplied by per-site and per-posture factors.

        Parameters
        ----------
        by_site, by_posture : dict of str to float, optional
            Factors >= 0 by site name and by posture label (section 2.3.2).

        Returns
        -------
        MeasurementSet
        """
        if not by_site and not by_posture:
            return self
        w = self.weight.copy()
        for what, table, labels in (
            ("site", by_site, self.site),
            ("posture", by_posture, self.posture),
        ):
            for key, factor in (table or {}).items():
                sel = np.array([lab == str(key) for lab in labels])
                if not sel.any():
                    raise ValueError(f"{what} weight: no {what} {key!r} in {self.source}")
                if not (np.isfinite(factor) and factor >= 0):
                    raise ValueError(f"{what} weight {key}: expected a number >= 0, got {factor}")
                w[sel] *= factor
        return replace(self, weight=w)

    @property
    def has_load(self) -> bool:
        """True when the data declare gravity or an external force."""
        return self.gravity is not None or self.force is not None

    def posture_loads(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gravity, external force and its point per posture (order of :meth:`postures`).

        Returns
        -------
        gravity : array, shape (Q, 3)
            [m/s^2] in the world frame; zeros where not declared.
        force : array, shape (Q, 3)
            [N] in the world frame; zeros where not declared.
        force_point : array, shape (Q, 3)
            [m] in the end-effector frame; zeros (its origin) where not declared.
        """
        _labels, index, _readings = self.postures()
        first = np.unique(index, return_index=True)[1]
        out = []
        for name in ("gravity", "force", "force_point"):
            value = getattr(self, name)
            out.append(np.zeros((len(first), 3)) if value is None else value[first].copy())
        return out[0], out[1], out[2]

    def point_label(self, i: int) -> str:
        """``"posture P, site S (file:line)"`` for messages.

        Parameters
        ----------
        i : int
            Point index.

        Returns
        -------
        str
        """
        where = f" ({self.source}:{self.lines[i]})" if self.lines[i] else ""
        return f"posture {self.posture[i]}, site {self.site[i]}{where}"


def _str_tuple(labels) -> tuple[str, ...]:
    """``tuple(map(str, labels))``; a tuple of plain ``str`` (what the reader gives) itself."""
    if type(labels) is tuple and set(map(type, labels)) <= {str}:
        return labels  # str(s) is s for each: the same tuple, without a pass building it
    return tuple(map(str, labels))


def _load_rows(name: str, value, posture: tuple[str, ...]) -> np.ndarray:
    """A declared load column: (N, 3) finite, the same on every point of a posture."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (len(posture), 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected three finite numbers per point")
    first: dict[str, int] = {}
    for i, p in enumerate(posture):
        j = first.setdefault(str(p), i)
        if j != i and not np.array_equal(arr[i], arr[j]):
            raise ValueError(f"point {i}: posture {p} has a {name} that differs from point {j}")
    return arr


def _check_postures(posture, site, V: np.ndarray) -> tuple | None:
    """Points of one posture share readings; each (posture, site) appears once.

    Returns
    -------
    tuple or None
        On the fast path, what :meth:`MeasurementSet.postures` gives: the labels in
        order of appearance (tuple), each point's posture code (int array, shape (N,))
        and the first point of each posture (int array); None otherwise.
    """
    # the usual case at C speed; the loop below finds the first offence (its message)
    labels, names = _str_tuple(posture), _str_tuple(site)
    if len(labels) == len(names):
        # labels as integer codes (in order of appearance): each (posture, site) pair
        # once, and every point's readings those of its posture's first point
        n = len(labels)
        p_of = {p: k for k, p in enumerate(dict.fromkeys(labels))}
        s_of = {s: k for k, s in enumerate(dict.fromkeys(names))}
        pc = np.fromiter(map(p_of.__getitem__, labels), dtype=np.int64, count=n)
        sc = np.fromiter(map(s_of.__getitem__, names), dtype=np.int64, count=n)
        # without np.unique, whose first call imports numpy.ma (11 ms): sorted codes
        # all different; posture codes are numbered in order of appearance, so a
        # posture's first point is where its code exceeds every code before it
        pairs = np.sort(pc * max(len(s_of), 1) + sc)
        if n < 2 or bool(np.all(pairs[1:] != pairs[:-1])):
            top = np.maximum.accumulate(pc)
            new = np.zeros(n, bool)
            new[:1] = True
            np.greater(pc[1:], top[:-1], out=new[1:])
            first_point = np.flatnonzero(new)
            if np.array_equal(V, V[first_point[pc]]):
                return tuple(p_of), pc.astype(int, copy=False), first_point
    first: dict[str, int] = {}
    seen: set[tuple[str, str]] = set()
    for i, (p, s) in enumerate(zip(posture, site, strict=True)):
        key = (str(p), str(s))
        if key in seen:
            raise ValueError(f"point {i}: posture {p}, site {s} appears twice")
        seen.add(key)
        j = first.setdefault(str(p), i)
        if j != i and not np.array_equal(V[i], V[j]):
            raise ValueError(f"point {i}: posture {p} has readings that differ from point {j}")
    return None  # checked point by point (the fast path did not decide)
