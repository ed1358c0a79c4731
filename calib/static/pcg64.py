"""``np.random.default_rng(seed).uniform`` in plain Python, the same numbers.

The structural report (:mod:`calib.static.determined`) draws a few hundred
seeded joint values; importing ``numpy.random`` for them costs about 8 ms of
every ``calbench calibrate`` process, more than the draws. :class:`Uniform`
is numpy's generator for an integer seed, written out: ``SeedSequence`` (its
hash mixing of the seed into a pool of four 32-bit words, then four 64-bit
words of state), ``PCG64`` (a 128-bit linear congruential state, XSL-RR
output) and ``Generator.uniform`` (``low + (high - low) * u`` with
``u = (next64 >> 11) * 2**-53``). ``tests/test_fit10k_kernels.py`` compares it
with numpy's bit for bit.
"""

from __future__ import annotations

from itertools import cycle

import numpy as np

__all__ = ["Uniform"]

_M32 = 0xFFFFFFFF
_M64 = (1 << 64) - 1
_M128 = (1 << 128) - 1
# numpy/random/bit_generator.pyx (SeedSequence) and pcg64.h
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R = 0xCA01F9DD, 0x4973F715
_XSHIFT = 16
_POOL_SIZE = 4
_PCG_MULT = (2549297995355413924 << 64) + 4865540595714422341


def _words(n: int) -> list[int]:
    """An integer seed as 32-bit words, least significant first (``[0]`` for 0)."""
    if n < 0:
        raise ValueError("seed: expected an integer >= 0")
    out = [n & _M32]
    n >>= 32
    while n:
        out.append(n & _M32)
        n >>= 32
    return out


def _pool(seed: int) -> list[int]:
    """``SeedSequence(seed).pool``."""
    entropy = _words(seed)
    hash_const = _INIT_A

    def hashmix(value: int) -> int:
        nonlocal hash_const
        value ^= hash_const
        hash_const = (hash_const * _MULT_A) & _M32
        value = (value * hash_const) & _M32
        return value ^ (value >> _XSHIFT)

    def mix(x: int, y: int) -> int:
        result = (_MIX_MULT_L * x - _MIX_MULT_R * y) & _M32
        return result ^ (result >> _XSHIFT)

    pool = [hashmix(entropy[i] if i < len(entropy) else 0) for i in range(_POOL_SIZE)]
    for i_src in range(_POOL_SIZE):
        for i_dst in range(_POOL_SIZE):
            if i_src != i_dst:
                pool[i_dst] = mix(pool[i_dst], hashmix(pool[i_src]))
    for i_src in range(_POOL_SIZE, len(entropy)):
        for i_dst in range(_POOL_SIZE):
            pool[i_dst] = mix(pool[i_dst], hashmix(entropy[i_src]))
    return pool


def _state64(pool: list[int], n_words: int) -> list[int]:
    """``SeedSequence.generate_state(n_words, np.uint64)``."""
    hash_const = _INIT_B
    words = []
    for value in (v for v, _ in zip(cycle(pool), range(2 * n_words), strict=False)):
        value ^= hash_const
        hash_const = (hash_const * _MULT_B) & _M32
        value = (value * hash_const) & _M32
        words.append(value ^ (value >> _XSHIFT))
    return [words[2 * i] | (words[2 * i + 1] << 32) for i in range(n_words)]


class Uniform:
    """The uniform draws of ``np.random.default_rng(seed)``, in order.

    Parameters
    ----------
    seed : int
        A seed >= 0, as given to ``np.random.default_rng``.
    """

    def __init__(self, seed: int) -> None:
        s0, s1, i0, i1 = _state64(_pool(int(seed)), 4)
        self._inc = ((((i0 << 64) | i1) << 1) | 1) & _M128
        self._state = 0
        self._step()
        self._state = (self._state + ((s0 << 64) | s1)) & _M128
        self._step()

    def _step(self) -> None:
        self._state = (self._state * _PCG_MULT + self._inc) & _M128

    def _next64(self) -> int:
        self._step()
        s = self._state
        x = ((s >> 64) ^ s) & _M64
        rot = s >> 122
        return ((x >> rot) | (x << ((-rot) & 63))) & _M64

    def uniform(self, low: float, high: float, n: int) -> np.ndarray:
        """``Generator.uniform(low, high, n)``: the next ``n`` draws.

        Parameters
        ----------
        low, high : float
            Bounds (``high - low`` finite).
        n : int
            Number of draws.

        Returns
        -------
        array, shape (n,)
            ``low + (high - low) * u`` for each next double ``u`` in [0, 1).
        """
        lo, span = float(low), float(high) - float(low)
        if not np.isfinite(span):
            raise OverflowError("high - low range exceeds valid bounds")
        scale = 1.0 / 9007199254740992.0
        return np.array([lo + span * ((self._next64() >> 11) * scale) for _ in range(n)])
