"""The anti-alias FIR and decimation, compiled: bit for bit :func:`calib.frf.filters.decimate`.

:func:`calib.frf.filters.decimate` (scipy's ``resample_poly`` with the
Kaiser taps of :mod:`calib.frf.filters`) is the reference: its polyphase
loop makes one multiply-add per tap and output, about 1.7e9 of them for the
modal test's 60 accelerometer channels, as long as the simulation itself.
:func:`decimate` computes the very same sums in the very same order (each
output ``y[m] = sum_j h[j] x[q m + (L - 1) / 2 - j]``, accumulated from zero
over ascending input index, no fused multiply-add), so its result is
identical to the last bit, but with numba, across channels in SIMD lanes,
from the time-major layout MuJoCo's ``rollout`` writes. Without numba it
calls the reference.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.frf.filters import decimate as reference_decimate

__all__ = ["compiled", "decimate", "scaled_sum"]

#: from this many channels on, SIMD lanes across channels beat registers across outputs
_MANY = 16


@cache
def _kernel() -> Any:
    """The numba kernel, compiled on first use (cached on disk); None without numba."""
    try:
        import numba
    except ImportError:  # the reference does the same, slower
        return None

    # fastmath stays off: no reassociation, no contraction into fma, so that every
    # sum is rounded exactly as scipy's loop rounds it
    @numba.njit(cache=True, nogil=True, fastmath=False)
    def fir_down(x, h, q, out):  # pragma: no cover - compiled
        G, N, C = x.shape
        M = out.shape[1]
        L = h.shape[0]
        half = (L - 1) // 2
        B = 8  # outputs per block: independent sums the CPU overlaps
        acc = np.empty((B, C))
        for g in range(G):
            m = 0
            while m < M:
                first = q * m + half - (L - 1)
                if first >= 0 and q * (m + B - 1) + half <= N - 1 and m + B <= M:
                    # B whole outputs: tap k meets input first + q b + k in output m + b
                    for b in range(B):
                        for c in range(C):
                            acc[b, c] = 0.0
                    for k in range(L):
                        w = h[L - 1 - k]
                        for b in range(B):
                            xi = first + q * b + k
                            for c in range(C):
                                acc[b, c] = acc[b, c] + x[g, xi, c] * w
                    for b in range(B):
                        for c in range(C):
                            out[g * C + c, m + b] = acc[b, c]
                    m += B
                    continue
                # near the ends: the inputs that exist, still in ascending order
                lo = max(first, 0)
                hi = min(q * m + half, N - 1)
                for c in range(C):
                    acc[0, c] = 0.0
                for xi in range(lo, hi + 1):
                    w = h[q * m + half - xi]
                    for c in range(C):
                        acc[0, c] = acc[0, c] + x[g, xi, c] * w
                for c in range(C):
                    out[g * C + c, m] = acc[0, c]
                m += 1

    @numba.njit(cache=True, nogil=True, fastmath=False)
    def fir_down_few(x, h, q, out):  # pragma: no cover - compiled
        # few channels: one channel at a time, four outputs in registers
        G, N, C = x.shape
        M = out.shape[1]
        L = h.shape[0]
        half = (L - 1) // 2
        for g in range(G):
            for c in range(C):
                m = 0
                while m < M:
                    first = q * m + half - (L - 1)
                    if first >= 0 and q * (m + 3) + half <= N - 1 and m + 4 <= M:
                        a0 = 0.0
                        a1 = 0.0
                        a2 = 0.0
                        a3 = 0.0
                        for k in range(L):
                            w = h[L - 1 - k]
                            xi = first + k
                            a0 = a0 + x[g, xi, c] * w
                            a1 = a1 + x[g, xi + q, c] * w
                            a2 = a2 + x[g, xi + 2 * q, c] * w
                            a3 = a3 + x[g, xi + 3 * q, c] * w
                        out[g * C + c, m] = a0
                        out[g * C + c, m + 1] = a1
                        out[g * C + c, m + 2] = a2
                        out[g * C + c, m + 3] = a3
                        m += 4
                        continue
                    lo = max(first, 0)
                    hi = min(q * m + half, N - 1)
                    a0 = 0.0
                    for xi in range(lo, hi + 1):
                        a0 = a0 + x[g, xi, c] * h[q * m + half - xi]
                    out[g * C + c, m] = a0
                    m += 1

    @numba.njit(cache=True, nogil=True, fastmath=False)
    def scaled_sum(x, a, n, b, out):  # pragma: no cover - compiled
        # out[t, c] = a x[t, c] + b n[c, t]: both products rounded, then their sum, as
        # numpy's v = a * x; v = v + b * n; in blocks of T samples so that the
        # transposed reads of n stay in the cache
        N, C = x.shape
        T = 64
        for t0 in range(0, N, T):
            t1 = min(t0 + T, N)
            for c in range(C):
                for t in range(t0, t1):
                    out[t, c] = a * x[t, c] + b * n[c, t]

    return fir_down, fir_down_few, scaled_sum


def compiled() -> bool:
    """Whether :func:`decimate` runs the compiled kernel (numba importable)."""
    return _kernel() is not None


@cache
def _taps(factor: int) -> np.ndarray:
    """The Kaiser taps :func:`calib.frf.filters.decimate` uses for ``factor``."""
    from calib.frf.filters import _lowpass_taps

    return np.ascontiguousarray(_lowpass_taps(0.8 / factor, 1.0 / factor), dtype=float)


def decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Anti-alias low-pass and keep every ``factor``-th sample, along the last axis.

    Identical, bit for bit, to ``calib.frf.filters.decimate(x, factor, axis=-1)``
    (tests/test_fir.py compares them).

    Parameters
    ----------
    x : array, shape (..., n_samples)
        Finite samples, any unit. Fastest when its memory is time-major
        (the last axis has the largest stride, as in a transposed view of
        ``rollout``'s ``sensordata``): the kernel then reads it in place.
    factor : int
        Decimation factor (>= 2).

    Returns
    -------
    array, shape (..., ceil(n_samples / factor)), C-contiguous
        In the unit of ``x``, sampled at ``fs / factor``.

    Raises
    ------
    CalibInputError
        On NaN or inf samples (as the reference).
    """
    kernel = _kernel()
    x = np.asarray(x, dtype=float)
    if kernel is None or x.ndim == 0 or int(factor) < 2 or x.shape[-1] == 0:
        return reference_decimate(x, factor, axis=-1)
    if not np.all(np.isfinite(x)):
        bad = int(np.count_nonzero(~np.isfinite(x)))
        raise CalibInputError(f"x: expected finite samples, found {bad} NaN or inf")
    q = int(factor)
    lead, n = x.shape[:-1], x.shape[-1]
    m = -(-n // q)
    xt = _time_major(x)
    out = np.empty((int(np.prod(lead, dtype=int)), m))
    many, few, _ = kernel
    (many if xt.shape[2] >= _MANY else few)(xt, _taps(q), q, out)
    return out.reshape(*lead, m)


def _time_major(x: np.ndarray) -> np.ndarray:
    """``x`` of shape (..., n) as a (G, n, C) array, rows ``g C + c`` in C order of ``...``.

    A view when ``x`` is the transpose of a (G, n, C) array whose channels are
    adjacent in memory (``np.transpose(sensordata[:, :, a:b], (0, 2, 1))``);
    otherwise a time-major copy.
    """
    n = x.shape[-1]
    if x.ndim == 3:
        v = np.transpose(x, (0, 2, 1))
        if v.strides[2] == v.itemsize and abs(v.strides[1]) >= v.shape[2] * v.itemsize:
            return v
    rows = x.reshape(-1, n)
    return np.ascontiguousarray(rows.T)[None]


def scaled_sum(
    x: np.ndarray, a: float, n: np.ndarray, b: float, out: np.ndarray | None = None
) -> np.ndarray:
    """``a x + b n`` rounded as numpy's ``v = a * x; v = v + b * n``, laid out time-major.

    The transducer's output plus its noise (:func:`bench.vibration.daq.acquire`)
    in one pass and in the layout :func:`decimate` reads fastest.

    Parameters
    ----------
    x : array, shape (n_channels, n_samples)
        Signal; a transposed time-major view (channels adjacent in memory) is
        read in place.
    a : float
        Its scale.
    n : array, shape (n_channels, n_samples)
        Noise samples (C-contiguous).
    b : float
        Their scale.
    out : array, shape (n_samples, n_channels), optional
        C-contiguous buffer to write into (reused across blocks: no new pages).

    Returns
    -------
    array, shape (n_channels, n_samples)
        A transposed view of a C-contiguous (n_samples, n_channels) array.
    """
    kernel = _kernel()
    if kernel is None:
        v = a * np.asarray(x, float)
        return v + b * n
    xt = np.asarray(x, float).T
    if out is None or out.shape != xt.shape or not out.flags.c_contiguous:
        out = np.empty(xt.shape)
    kernel[2](xt, float(a), np.ascontiguousarray(n, dtype=float), float(b), out)
    return out.T
