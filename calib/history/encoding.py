"""How the store encodes a session's bulk: spectra at the precision of the measurement.

A parameter spectrum is known to its standard error ``std`` per line; storing
its value to 16 digits keeps noise. Version 3 of the store keeps (encoding
``q10``):

- ``std`` as float32 (relative rounding at most ``2**-24``: the std of a std
  estimated from a few averages is uncertain by several per cent);
- the real and the imaginary part of the value as int32 multiples of the step
  ``std32 * 2**-10`` (``std32`` the stored std): a rounding error of at most
  ``std / 2048`` per part, whose variance is ``2**-20 / 6`` (about 1.6e-7) of
  the measurement's own, so the change statistics move by at most about
  ``2**-10`` of a standard deviation (the bound is derived in
  :func:`quantization_bound`);

deflated together (zlib). A spectrum whose std is outside float32's normal
range, or whose value is more than ``2**21`` standard errors from zero (the
int32 range), is kept exactly instead (encoding ``f8``: float64 real, imag and
std, deflated). The frequency lines are stored once per distinct grid (table
``grids``, keyed by the SHA-256 of their float64 bytes): every session of a
robot has the same lines. The ``calbench-result/1`` record is kept exactly,
as deflated UTF-8 JSON.

The functions named ``calbench_*`` in :data:`SQL_FUNCTIONS` are registered on
each connection, so that the migration to version 3
(:data:`calib.history.schema.MIGRATIONS`) is a plain SQL script.
"""

from __future__ import annotations

import hashlib
import math
import sqlite3
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np

from calib.errors import CalibInputError

__all__ = [
    "QUANTUM_BITS",
    "SQL_FUNCTIONS",
    "decode_spectrum",
    "deflate_text",
    "encode_spectrum",
    "grid_key",
    "inflate_text",
    "quantization_bound",
    "register_functions",
]

#: The value step is ``std * 2**-QUANTUM_BITS``.
QUANTUM_BITS = 10
_INT32_MAX = 2**31 - 1
_F32 = np.finfo(np.float32)


def _f8(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def grid_key(freq_hz: np.ndarray) -> tuple[str, bytes]:
    """The content key and bytes of a grid of frequency lines.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Lines [Hz].

    Returns
    -------
    sha256 : str
        Hex SHA-256 of the little-endian float64 bytes.
    data : bytes
        Those bytes (``8 * n_freq``).
    """
    data = _f8(freq_hz)
    return hashlib.sha256(data).hexdigest(), data


def encode_spectrum(value: np.ndarray, std: np.ndarray) -> tuple[str, bytes]:
    """The stored form of a spectrum's values and standard errors.

    Parameters
    ----------
    value : complex array, shape (n_freq,)
        Estimates [unit].
    std : array, shape (n_freq,)
        Their complex standard errors [unit], finite and > 0.

    Returns
    -------
    encoding : str
        ``"q10"`` (quantized, module docstring) or ``"f8"`` (exact).
    data : bytes
        Deflated payload: ``q10`` std float32, real int32, imag int32; ``f8``
        real, imag, std float64 (little-endian, ``n_freq`` each).
    """
    v = np.asarray(value, dtype=complex)
    s = np.asarray(std, dtype=float)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        s32 = s.astype("<f4")
        step = s32.astype(float) * 2.0**-QUANTUM_BITS
        qr, qi = np.rint(v.real / step), np.rint(v.imag / step)
    fits = (
        np.all(np.isfinite(s32))
        and np.all(s32 >= _F32.tiny)
        and np.all(np.abs(qr) <= _INT32_MAX)
        and np.all(np.abs(qi) <= _INT32_MAX)
    )
    if fits:
        payload = s32.tobytes() + qr.astype("<i4").tobytes() + qi.astype("<i4").tobytes()
        return f"q{QUANTUM_BITS}", zlib.compress(payload, 9)
    return "f8", zlib.compress(_f8(v.real) + _f8(v.imag) + _f8(s), 9)


def decode_spectrum(encoding: str, data: bytes, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """The values and standard errors of a stored spectrum (inverse of :func:`encode_spectrum`).

    Parameters
    ----------
    encoding : str
        ``"q10"`` or ``"f8"``.
    data : bytes
        The deflated payload.
    n : int
        Number of lines of its grid.
    what : str
        The spectrum, for error messages.

    Returns
    -------
    value : complex array, shape (n,)
    std : array, shape (n,)

    Raises
    ------
    CalibInputError
        An unknown encoding or a payload of the wrong length (a damaged row).
    """
    try:
        raw = zlib.decompress(data)
    except (zlib.error, TypeError):
        raise CalibInputError(f"store: {what}: payload is not deflated data") from None
    if encoding == f"q{QUANTUM_BITS}" and len(raw) == 12 * n:
        s = np.frombuffer(raw, "<f4", n, 0).astype(float)
        step = s * 2.0**-QUANTUM_BITS
        re = np.frombuffer(raw, "<i4", n, 4 * n).astype(float)
        im = np.frombuffer(raw, "<i4", n, 8 * n).astype(float)
        return re * step + 1j * (im * step), s
    if encoding == "f8" and len(raw) == 24 * n:
        a = np.frombuffer(raw, "<f8").astype(float).reshape(3, n)
        return a[0] + 1j * a[1], a[2].copy()
    raise CalibInputError(
        f"store: {what}: {len(raw)} bytes of encoding {encoding!r} do not hold {n} lines"
    )


def quantization_bound(z: np.ndarray, baseline: int) -> np.ndarray:
    """Largest change of a spectrum's ``z`` (:func:`~calib.history.changes.change_z`) by ``q10``.

    First order in the rounding. Each stored part errs by at most ``step / 2``
    with ``step = std 2**-10``, so a value by ``q std``, ``q = 2**-10 / sqrt(2)``.
    With ``sigma >= std`` and ``sigma >= 1 / sqrt(W)`` (``W`` the sum of the
    baseline weights ``1 / std^2``), the session's value moves ``delta`` by at
    most ``q sigma`` and the weighted baseline mean by at most
    ``q sqrt(k / W) <= q sqrt(k) sigma`` (Cauchy-Schwarz over the ``k``
    baseline sessions). Each weighted residual of the Birge ratio moves by at
    most ``q (1 + sqrt(k))``, so the pooled ``R`` by at most
    ``q (1 + sqrt(k)) sqrt(k / (k - 1))`` (``N = k L`` terms over ``(k - 1) L``
    degrees of freedom), and ``sigma`` relatively by no more than that (``R``
    floored at 1). Hence ``|dz| <= q (1 + sqrt(k)) (1 + z sqrt(k / (k - 1)))``
    (``k = 1``: ``2 q``), plus a generous ``64 * 2**-24 (1 + z)`` for the float32
    std (a relative rounding of ``2**-24`` moves weights, mean and ``sigma`` by a
    few times that).

    Parameters
    ----------
    z : array, any shape
        The statistics at full precision (dimensionless).
    baseline : int
        Number ``k`` of baseline sessions.

    Returns
    -------
    array, shape of ``z``
        The bound on ``|z_stored - z|``.
    """
    k = int(baseline)
    q = 2.0**-QUANTUM_BITS / math.sqrt(2.0)
    za = np.abs(np.asarray(z, dtype=float))
    r_term = math.sqrt(k / (k - 1)) if k > 1 else 0.0
    return q * (1 + math.sqrt(k)) * (1 + za * r_term) + 64 * 2.0**-24 * (1 + za)


def deflate_text(text: str | None) -> bytes | None:
    """UTF-8 ``text`` deflated (zlib, level 9); None stays None.

    Parameters
    ----------
    text : str or None
        The text to store.

    Returns
    -------
    bytes or None
        zlib data of its UTF-8 bytes.
    """
    return None if text is None else zlib.compress(text.encode("utf-8"), 9)


def inflate_text(data: bytes | str | None) -> str | None:
    """The text of :func:`deflate_text` (text as stored before version 3 passes through).

    Parameters
    ----------
    data : bytes, str or None
        As stored: deflated bytes (version 3) or text (before).

    Returns
    -------
    str or None
        The text.
    """
    if data is None or isinstance(data, str):
        return data
    try:
        return zlib.decompress(data).decode("utf-8")
    except (zlib.error, UnicodeDecodeError):
        raise CalibInputError("store: a session's record is not deflated UTF-8 text") from None


def _sql_encoding(n: int, real: bytes, imag: bytes, std: bytes) -> str:
    return encode_spectrum(*_v2_arrays(n, real, imag, std))[0]


def _sql_pack(n: int, real: bytes, imag: bytes, std: bytes) -> bytes:
    return encode_spectrum(*_v2_arrays(n, real, imag, std))[1]


def _v2_arrays(n: int, real: bytes, imag: bytes, std: bytes) -> tuple[np.ndarray, np.ndarray]:
    def arr(b: bytes) -> np.ndarray:
        a = np.frombuffer(b, "<f8").astype(float)
        if a.size != n:
            raise ValueError(f"a version-2 spectrum holds {a.size} values, expected {n}")
        return a

    return arr(real) + 1j * arr(imag), arr(std)


#: SQL functions the migration scripts call: name -> (number of arguments, function).
SQL_FUNCTIONS: dict[str, tuple[int, Callable[..., Any]]] = {
    "calbench_sha256": (1, lambda b: grid_key(np.frombuffer(b, "<f8"))[0]),
    "calbench_encoding": (4, _sql_encoding),
    "calbench_pack": (4, _sql_pack),
    "calbench_deflate": (1, lambda t: deflate_text(None if t is None else str(t))),
}


def register_functions(conn: sqlite3.Connection) -> None:
    """Register :data:`SQL_FUNCTIONS` on ``conn`` (deterministic functions).

    Parameters
    ----------
    conn : sqlite3.Connection
        The connection that runs the migration scripts.
    """
    for name, (n_args, fn) in SQL_FUNCTIONS.items():
        conn.create_function(name, n_args, fn, deterministic=True)
