"""BLAS threads for the static fit: one, because its dense solves are small.

A calibration Jacobian is tall and narrow (up to ~10^5 rows, tens of
columns): its QR blocks, products with ``m``-vectors and the ``m x m`` SVDs
give a BLAS thread too little work to pay for its start and synchronization,
and on a shared machine a second thread waits for a busy core. Measured on
the 2-core development machine (``benchmarks/bench_calibrate_floor.py``,
README "Benchmarks"): one OpenBLAS thread fits the A4 several times faster
than two, at 36 and at 10,000 postures. :func:`fit_threads` limits BLAS to
:data:`FIT_THREADS` threads for the duration of a fit
(:func:`calib.static.identify.identify`, :func:`calib.static.base.select_base`)
and restores the caller's setting afterwards; the rest of a program keeps its
threads. Sums of very long vectors depend on the thread count in their last
bits, so one thread also makes large fits reproducible from machine to machine.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from functools import wraps
from typing import ParamSpec, TypeVar

__all__ = ["FIT_THREADS", "assume_limited", "fit_threads", "limited"]

#: BLAS threads during a fit; None leaves the caller's setting (benchmarks compare)
FIT_THREADS: int | None = 1

#: how many ``fit_threads`` / ``assume_limited`` blocks are open: inside one, BLAS is
#: already at FIT_THREADS, so a nested fit does not ask threadpoolctl again
_DEPTH = 0

_P = ParamSpec("_P")
_R = TypeVar("_R")


@contextlib.contextmanager
def fit_threads() -> Iterator[None]:
    """Limit BLAS to :data:`FIT_THREADS` threads inside the ``with`` block.

    Nested fits (a base selection inside an identification) keep the outer
    limit; without ``threadpoolctl`` nothing is limited.

    Yields
    ------
    None
    """
    global _DEPTH
    if FIT_THREADS is None or _DEPTH:
        yield
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a declared dependency
        yield
        return
    with threadpool_limits(limits=FIT_THREADS, user_api="blas"):
        _DEPTH += 1
        try:
            yield
        finally:
            _DEPTH -= 1


@contextlib.contextmanager
def assume_limited() -> Iterator[None]:
    """Fits inside the ``with`` block take BLAS to be at :data:`FIT_THREADS` already.

    For a caller that knows it: ``calbench calibrate`` when OpenBLAS was
    loaded with ``OPENBLAS_NUM_THREADS=1`` (:mod:`bench.cli.blas_start`).
    threadpoolctl's import and its survey of the loaded libraries (10-20 ms)
    are then not paid; the arithmetic is the same, on one thread either way.

    Yields
    ------
    None
    """
    global _DEPTH
    _DEPTH += 1
    try:
        yield
    finally:
        _DEPTH -= 1


def limited(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorator: run ``fn`` inside :func:`fit_threads`.

    Parameters
    ----------
    fn : callable
        A fit.

    Returns
    -------
    callable
        ``fn`` with BLAS limited while it runs.
    """

    @wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with fit_threads():
            return fn(*args, **kwargs)

    return wrapper
