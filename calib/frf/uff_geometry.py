"""UFF geometry for FRF files: nodes (dataset 2411) and their coordinate systems (dataset 2420).

A modal tool animates mode shapes on the nodes of dataset 2411 and reads a
response direction ``+X`` of dataset 58 in the node's *displacement*
coordinate system, which dataset 2420 defines. :class:`UFFGeometry` holds
the nodes' global coordinates and the axes of each node's displacement
frame (an accelerometer's axes, the shaker's push direction); coordinate
system 1 is the global frame. Layouts (I-DEAS universal file, as pyuff
reads them):

- 2411, per node: ``4I10`` (label, export CS, displacement CS, colour),
  then ``3D25.16`` (coordinates in the export CS);
- 2420: ``I10`` part UID, ``40A2`` part name, then per coordinate system
  ``3I10`` (label, type 0 = Cartesian, colour), ``40A2`` name and four
  ``3D25.16`` rows: the local x, y and z axes in global coordinates, then
  the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError

__all__ = ["GLOBAL_CS", "UFFGeometry"]

GLOBAL_CS = 1
"""Label of the global coordinate system in dataset 2420."""


@dataclass(frozen=True, eq=False)
class UFFGeometry:
    """Nodes with global coordinates and a displacement frame each.

    Attributes
    ----------
    node_ids : array of int, shape (n_nodes,)
        Node labels (1 .. 99999999), distinct.
    coordinates : array, shape (n_nodes, 3)
        Global coordinates [m].
    frames : array, shape (n_nodes, 3, 3)
        Columns: the node's displacement x, y, z axes in global coordinates
        (orthonormal, right-handed).
    names : tuple of str
        Node names (coordinate-system names in 2420, at most 40 characters).
    """

    node_ids: np.ndarray
    coordinates: np.ndarray
    frames: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        ids = np.asarray(self.node_ids)
        if ids.ndim != 1 or ids.size == 0 or not np.issubdtype(ids.dtype, np.integer):
            raise CalibInputError("node_ids: expected a non-empty 1-D array of integers")
        if np.any(ids < 1) or np.any(ids > 99_999_999) or np.unique(ids).size != ids.size:
            raise CalibInputError("node_ids: expected distinct labels 1 .. 99999999")
        xyz = np.asarray(self.coordinates, dtype=float)
        R = np.asarray(self.frames, dtype=float)
        n = ids.size
        if xyz.shape != (n, 3) or not np.all(np.isfinite(xyz)):
            raise CalibInputError(f"coordinates: expected {n} finite rows of 3 [m]")
        if R.shape != (n, 3, 3) or not np.all(np.isfinite(R)):
            raise CalibInputError(f"frames: expected shape ({n}, 3, 3)")
        eye = np.einsum("nji,njk->nik", R, R)
        if np.max(np.abs(eye - np.eye(3))) > 1e-9 or np.any(np.linalg.det(R) < 0):
            raise CalibInputError("frames: expected right-handed orthonormal axes (columns)")
        names = tuple(self.names)
        if len(names) != n or any(not isinstance(s, str) or len(s) > 40 for s in names):
            raise CalibInputError(f"names: expected {n} names of at most 40 characters")
        for s in names:
            if not s.isascii() or not s.isprintable():
                raise CalibInputError(f"names: expected printable ASCII, got {s!r}")
        object.__setattr__(self, "node_ids", ids.astype(int))
        object.__setattr__(self, "coordinates", xyz)
        object.__setattr__(self, "frames", R)
        object.__setattr__(self, "names", names)

    def cs_label(self, node: int) -> int:
        """Coordinate-system label of a node's displacement frame (2420).

        Parameters
        ----------
        node : int
            A node label of ``node_ids``.

        Returns
        -------
        int
            ``GLOBAL_CS + 1 + index`` of the node.
        """
        hit = np.flatnonzero(self.node_ids == node)
        if hit.size == 0:
            raise CalibInputError(f"node {node}: not in the geometry")
        return GLOBAL_CS + 1 + int(hit[0])

    def uff_lines(self) -> list[str]:
        """Datasets 2420 (global frame, then one frame per node) and 2411, as lines.

        Returns
        -------
        list of str
            Lines without line ends, delimiters included.
        """
        out = ["    -1", "  2420", f"{1:10d}", f"{'calbench':<80s}"]
        frames = [("global", np.eye(3), np.zeros(3))]
        frames += [
            (name, R, p)
            for name, R, p in zip(self.names, self.frames, self.coordinates, strict=True)
        ]
        for k, (name, R, p) in enumerate(frames):
            out.append(f"{GLOBAL_CS + k:10d}{0:10d}{8:10d}")
            out.append(f"{name:<80s}")
            for row in (*R.T, p if k else np.zeros(3)):
                out.append("".join(f"{v:25.16E}" for v in row))
        out.append("    -1")
        out += ["    -1", "  2411"]
        for k, (node, p) in enumerate(zip(self.node_ids, self.coordinates, strict=True)):
            out.append(f"{node:10d}{GLOBAL_CS:10d}{GLOBAL_CS + 1 + k:10d}{8:10d}")
            out.append("".join(f"{v:25.16E}" for v in p))
        out.append("    -1")
        return out
