"""UFF dataset 58: code tables, record classes and field formatting shared by reader and writer.

See :mod:`calib.frf.uff58` for the layout of a dataset 58.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer_in

__all__ = [
    "DATA_NAMES",
    "DATA_TYPES",
    "DELIMITER",
    "DIRECTIONS",
    "DIRECTION_NAMES",
    "EXACT_ABSCISSA",
    "FUNCTION_NAMES",
    "FUNCTION_TYPES",
    "UFF58FRF",
    "PathLike",
    "UFF58Axis",
    "UFF58Record",
    "check_text",
    "e_format",
]

FUNCTION_TYPES = {
    "general": 0,
    "time response": 1,
    "auto spectrum": 2,
    "cross spectrum": 3,
    "FRF": 4,
    "transmissibility": 5,
    "coherence": 6,
    "auto correlation": 7,
    "cross correlation": 8,
    "PSD": 9,
    "ESD": 10,
    "probability density function": 11,
    "spectrum": 12,
    "cumulative frequency distribution": 13,
    "peaks valley": 14,
    "stress/cycles": 15,
    "strain/cycles": 16,
    "orbit": 17,
    "mode indicator function": 18,
    "force pattern": 19,
    "partial power": 20,
    "partial coherence": 21,
    "eigenvalue": 22,
    "eigenvector": 23,
    "shock response spectrum": 24,
    "finite impulse response filter": 25,
    "multiple coherence": 26,
    "order function": 27,
}
"""Record 6 field 1: function type codes of dataset 58."""

DATA_TYPES = {
    "unknown": 0,
    "general": 1,
    "stress": 2,
    "strain": 3,
    "temperature": 5,
    "heat flux": 6,
    "displacement": 8,
    "reaction force": 9,
    "velocity": 11,
    "acceleration": 12,
    "force": 13,
    "pressure": 15,
    "mass": 16,
    "time": 17,
    "frequency": 18,
    "rpm": 19,
    "order": 20,
}
"""Records 8-11 field 1: specific data types (13 is "excitation force")."""

DATA_NAMES = {v: k for k, v in DATA_TYPES.items()}
"""Data type code -> name (inverse of :data:`DATA_TYPES`)."""

FUNCTION_NAMES = {v: k for k, v in FUNCTION_TYPES.items()}
"""Function type code -> name (inverse of :data:`FUNCTION_TYPES`)."""

DIRECTIONS = {"X": 1, "Y": 2, "Z": 3, "RX": 4, "RY": 5, "RZ": 6}
"""Record 6 direction codes of the positive directions (negative: minus)."""

DIRECTION_NAMES = {v: k for k, v in DIRECTIONS.items()}
"""Direction code (1 .. 6) -> name."""

EXACT_ABSCISSA = re.compile(r"^calbench abscissa (\S+) (\S+)\s*$")
"""ID line 5 as :func:`calib.frf.uff58_write.write_uff58` writes it: exact abscissa min, step."""

DELIMITER = "    -1"
"""Dataset delimiter line (I6)."""

PathLike = str | os.PathLike
"""A file path: str or path-like."""


@dataclass(frozen=True)
class UFF58Axis:
    """Data characteristics of one axis (records 8-11).

    Attributes
    ----------
    data_type : int
        Specific data type (:data:`DATA_TYPES`; 0 unknown).
    length_exp, force_exp, temperature_exp : int
        Unit exponents (relevant for general data types).
    label, units : str
        Axis label and units label, at most 20 characters each (``NONE``
        if unused).
    """

    data_type: int = 0
    length_exp: int = 0
    force_exp: int = 0
    temperature_exp: int = 0
    label: str = "NONE"
    units: str = "NONE"

    def __post_init__(self) -> None:
        for name in ("data_type", "length_exp", "force_exp", "temperature_exp"):
            value = getattr(self, name)
            width = 10 if name == "data_type" else 5
            integer_in(value, name, -(10 ** (width - 1)) + 1, 10**width - 1)
        for name in ("label", "units"):
            check_text(getattr(self, name), name, 20)

    @property
    def name(self) -> str:
        """Name of the data type (``"acceleration"``), or ``"type <n>"``."""
        return DATA_NAMES.get(self.data_type, f"type {self.data_type}")


@dataclass(frozen=True, eq=False)
class UFF58Record:
    """One dataset 58, as read.

    Attributes
    ----------
    id_lines : tuple of 5 str
        Records 1-5.
    function_type, function_id, version, load_case : int
        Record 6 fields 1-4.
    response_entity : str
        Record 6 field 5.
    response_node, response_direction : int
        Record 6 fields 6-7.
    reference_entity : str
        Record 6 field 8.
    reference_node, reference_direction : int
        Record 6 fields 9-10.
    ordinate_type : int
        Record 7 field 1 (2, 4, 5 or 6).
    even : bool
        Record 7 field 3 == 1.
    z_value : float
        Record 7 field 6.
    abscissa_axis, numerator_axis, denominator_axis, z_axis : UFF58Axis
        Records 8-11.
    x : array, shape (n,)
        Abscissa values (``min + k increment`` when even) [Hz or s].
    data : array, shape (n,)
        Ordinate values, complex for types 5 and 6, else real.
    """

    id_lines: tuple[str, ...]
    function_type: int
    function_id: int
    version: int
    load_case: int
    response_entity: str
    response_node: int
    response_direction: int
    reference_entity: str
    reference_node: int
    reference_direction: int
    ordinate_type: int
    even: bool
    z_value: float
    abscissa_axis: UFF58Axis
    numerator_axis: UFF58Axis
    denominator_axis: UFF58Axis
    z_axis: UFF58Axis
    x: np.ndarray
    data: np.ndarray

    def __post_init__(self) -> None:
        if len(self.id_lines) != 5:
            raise CalibInputError(f"id_lines: expected 5 lines, got {len(self.id_lines)}")
        if self.ordinate_type not in (2, 4, 5, 6):
            raise CalibInputError(
                f"ordinate_type: expected 2, 4, 5 or 6, got {self.ordinate_type!r}"
            )
        x = np.asarray(self.x, dtype=float)
        data = np.asarray(self.data, dtype=complex if self.ordinate_type in (5, 6) else float)
        if x.ndim != 1 or data.shape != x.shape:
            raise CalibInputError(
                f"x, data: expected two 1-D arrays of one length, got {x.shape} and {data.shape}"
            )
        object.__setattr__(self, "id_lines", tuple(self.id_lines))
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "data", data)

    @property
    def function_name(self) -> str:
        """Name of the function type (``"FRF"``), or ``"type <n>"``."""
        return FUNCTION_NAMES.get(self.function_type, f"type {self.function_type}")

    @property
    def ordinate(self) -> str:
        """``"<numerator>/<denominator>"`` data type names, or the numerator alone."""
        if self.denominator_axis.data_type == 0:
            return self.numerator_axis.name
        return f"{self.numerator_axis.name}/{self.denominator_axis.name}"


@dataclass(frozen=True, eq=False)
class UFF58FRF:
    """FRFs from one reference to several responses, read from datasets 58.

    Attributes
    ----------
    freq_hz : array, shape (n_freq,)
        Abscissa shared by all datasets [Hz] (or [s] for time functions).
    H : array, shape (n_outputs, n_freq)
        One row per dataset, in file order (complex, or real for real data).
    node_ids : array of int, shape (n_outputs,)
        Response nodes.
    directions : array of int, shape (n_outputs,)
        Response directions (-6 .. 6).
    ref_node, ref_direction : int
        Reference node and direction, shared by all datasets.
    function_type : int
        Function type code (4 = FRF).
    ordinate : str
        ``"<numerator>/<denominator>"`` data types, e.g.
        ``"acceleration/force"``.
    units : tuple of 2 str
        Units labels of the ordinate numerator and denominator.
    records : tuple of UFF58Record
        The datasets with all their header fields (the FRFs; coherence
        datasets are in ``coherence_records``).
    coherence : array, shape (n_outputs, n_freq), optional
        Coherence datasets (function type 6) of the same responses, in the
        order of ``H``; None if the file has none.
    coherence_records : tuple of UFF58Record
        Those datasets.
    estimator : str, optional
        The FRF estimator named in ID line 4 (``estimator <name>``), if any.
    """

    freq_hz: np.ndarray
    H: np.ndarray
    node_ids: np.ndarray
    directions: np.ndarray
    ref_node: int
    ref_direction: int
    function_type: int
    ordinate: str
    units: tuple[str, str]
    records: tuple[UFF58Record, ...]
    coherence: np.ndarray | None = None
    coherence_records: tuple[UFF58Record, ...] = ()
    estimator: str | None = None

    def __post_init__(self) -> None:
        freq = np.asarray(self.freq_hz, dtype=float)
        H = np.asarray(self.H)
        n = len(self.records)
        if freq.ndim != 1 or H.shape != (n, freq.size):
            raise CalibInputError(
                f"H: expected shape ({n}, {freq.size}) (records, abscissa), got {H.shape}"
            )
        for name in ("node_ids", "directions"):
            arr = np.asarray(getattr(self, name), dtype=int)
            if arr.shape != (n,):
                raise CalibInputError(f"{name}: expected {n} values, one per record")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "freq_hz", freq)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "records", tuple(self.records))
        if self.coherence is not None:
            coh = np.asarray(self.coherence, dtype=float)
            if coh.shape != H.shape:
                raise CalibInputError(f"coherence: expected shape {H.shape} like H")
            object.__setattr__(self, "coherence", coh)
        object.__setattr__(self, "coherence_records", tuple(self.coherence_records))


def check_text(text: object, name: str, width: int) -> str:
    """Validate a text field: printable ASCII of at most ``width`` characters.

    Parameters
    ----------
    text : object
        The field.
    name : str
        Argument name, the start of the error message.
    width : int
        Width of the field [characters].

    Returns
    -------
    str
        ``text``.

    Raises
    ------
    CalibInputError
        ``"<name>: expected a string, ..."`` or ``"<name>: expected at most
        <width> printable ASCII characters, ..."``.
    """
    if not isinstance(text, str):
        raise CalibInputError(f"{name}: expected a string, got {type(text).__name__}")
    if len(text) > width or not all(" " <= c <= "~" for c in text):
        raise CalibInputError(
            f"{name}: expected at most {width} printable ASCII characters, got {text!r}"
        )
    return text


def e_format(x: float, width: int, digits: int) -> str:
    """A number in Fortran ``E<width>.<digits>`` style (``"  1.00000E+01"`` for 10, 13, 5).

    Parameters
    ----------
    x : float
        The value.
    width, digits : int
        Field width and digits after the point.

    Returns
    -------
    str
        Right-aligned in ``width`` characters.
    """
    return f"{x:{width}.{digits}E}"
