"""Universal File Format dataset 58 (function at nodal DOF): write and read FRFs as ASCII.

Dataset 58 of the I-DEAS universal file format (SDRC; the same in Siemens
Simcenter Testlab, ME'scope, pyuff and most modal software) holds one
function per dataset. A dataset is a line ``    -1`` (I6), the dataset
number ``    58`` (I6), records 1-11 (one line each), the data lines, and
``    -1`` again:

===========  ==============================  =================================================
record       format                          content
===========  ==============================  =================================================
1-5          80A1                            ID lines (free text, never blank: ``NONE``);
                                             1 = description, 3 = date and time
6            2(I5,I10),2(1X,10A1,I10,I4)     function type (4 = FRF), function id, version,
                                             load case (0 = single point excitation),
                                             response entity, node, direction, reference
                                             entity, node, direction
7            3I10,3E13.5                     ordinate data type (2/4 real single/double,
                                             5/6 complex single/double), number of values,
                                             abscissa spacing (1 = even, 0 = uneven),
                                             abscissa minimum, increment, z-axis value
8-11         I10,3I5,2(1X,20A1)              data characteristics of the abscissa, ordinate
                                             numerator, ordinate denominator, z axis:
                                             specific data type, length, force and temperature
                                             unit exponents, axis label, units label
12           see below                       data values
===========  ==============================  =================================================

Directions: 0 scalar, 1/2/3 = +X/+Y/+Z translation, 4/5/6 = +X/+Y/+Z
rotation, negative for the negative directions. Data values, by case: real
single 6E13.5; complex single 6E13.5 (pairs re, im); real double even
4E20.12; real double uneven 2(E13.5,E20.12) (x, y); complex double even
4E20.12 (re, im, re, im); complex double uneven E13.5,2E20.12 (x, re, im).

Written here: one dataset per output, complex (or real) double precision,
even abscissa spacing (case 4E20.12). Each value has 13 significant digits,
so a real or imaginary part read back differs from the written one by at most
half a unit in the 13th digit, 5e-13 relative to that part (the format the
standard fixes for double precision; 17 digits would not fit in 20
columns). Record 7 holds the abscissa minimum and increment in E13.5, 6
significant digits; ID line 5 therefore carries them exactly as
``calbench abscissa <min> <increment>`` (17 digits, ``repr`` precision), and
the reader uses these when they round to the record-7 values. Other readers
see a standard file. Writes are atomic (temporary file in the same
directory, then :func:`os.replace`): a failure leaves the target as it was.

Optionally written with the FRFs: the geometry (datasets 2420 and 2411,
:mod:`calib.frf.uff_geometry`) first, coherence as datasets 58 of their own
(function type 6) after them, and the FRF estimator in ID line 4
(``estimator H1``).

The reader takes every dataset 58 of an ASCII universal file (other
datasets are skipped; binary 58b is refused with "not supported; export
ASCII" as soon as its header is seen), in any of the 8 data cases,
reading the fixed columns of the standard (``D`` exponents allowed) and
falling back to blank-separated numbers.
"""

from .uff58_format import (
    DATA_TYPES,
    FUNCTION_TYPES,
    UFF58FRF,
    UFF58Axis,
    UFF58Record,
)
from .uff58_read import read_uff58, read_uff58_records
from .uff58_write import write_uff58
from .uff_geometry import UFFGeometry

__all__ = [
    "DATA_TYPES",
    "FUNCTION_TYPES",
    "UFF58FRF",
    "UFF58Axis",
    "UFF58Record",
    "UFFGeometry",
    "read_uff58",
    "read_uff58_records",
    "write_uff58",
]
