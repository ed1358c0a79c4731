"""Transducers and the data acquisition chain of the vibration tests (thesis Figure 3.3).

Physical signals from the simulation (force [N], acceleration [m/s^2]) go
through what a real measurement does to them, in this order:

1. the transducer: sensitivity (load cell 5.73 mV/lb, triaxial accelerometer
   0.25 mV/g), its electrical noise (white, rms in volts), and, on the force
   (input) channel, 60 Hz hum from the 120 V mains;
2. the analyser's anti-alias filter and the sampling at the analyser's rate
   (a zero-phase FIR low-pass and decimation: :func:`calib.frf.filters.decimate`,
   computed bit for bit by the compiled :func:`bench.vibration.fir.decimate`);
3. AC-coupled signal conditioning (the static part removed), a gain chosen so
   the channel fills about half of +/- 10 V, and the ADC's quantization to
   ``bits`` bits;
4. back to physical units with the nominal sensitivity (what the analyser
   displays).

Every random draw comes from the generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.vibration.fir import compiled, decimate, scaled_sum
from calib.units import LBF, G

__all__ = ["ACCELEROMETER", "LOAD_CELL", "Transducer", "acquire"]


@dataclass(frozen=True)
class Transducer:
    """A sensor channel.

    Attributes
    ----------
    name : str
        Label of the channel.
    sensitivity : float
        Volts per physical unit [V/N] or [V/(m/s^2)].
    noise_v : float
        Electrical noise at the transducer output, rms over the simulation
        bandwidth [V].
    hum_v : float
        Amplitude of 60 Hz mains hum [V].
    """

    name: str
    sensitivity: float
    noise_v: float
    hum_v: float = 0.0


#: piezoelectric load cell, 5.73 mV/lb (thesis 3.3.4.1)
LOAD_CELL = Transducer("load cell", 5.73e-3 / LBF, noise_v=2e-6, hum_v=2e-5)
#: triaxial piezoresistive accelerometer, 0.25 mV/g (thesis 3.3.4.1)
ACCELEROMETER = Transducer("accelerometer", 0.25e-3 / G, noise_v=5e-7)


def acquire(
    x: np.ndarray,
    fs_sim: float,
    transducer: Transducer,
    rng: np.random.Generator,
    *,
    decimation: int,
    bits: int = 16,
    full_scale_v: float = 10.0,
    fill: float = 0.5,
    noise: bool = True,
) -> np.ndarray:
    """Measure physical signals through transducer, anti-alias filter and ADC.

    The ADC's gain is set per channel (per row of ``x``) so that 4 rms fill
    ``fill`` of the +/- ``full_scale_v`` range; its LSB ``2 full_scale_v / 2**bits``
    is then ``2 full_scale_v / 2**bits / gain / sensitivity`` in physical
    units, and every noisy reading is a whole multiple of that.

    Parameters
    ----------
    x : array, shape (..., n_samples)
        Physical signal sampled at ``fs_sim`` [N] or [m/s^2].
    fs_sim : float
        Simulation sample rate [Hz].
    transducer : Transducer
        Sensitivity, noise and hum of the channel.
    rng : numpy.random.Generator
        Source of the noise and of the hum's phase.
    decimation : int
        ``fs_sim / fs_analyser`` (1: no anti-alias filter).
    bits : int
        ADC resolution [bits].
    full_scale_v : float
        ADC range +/- ``full_scale_v`` [V].
    fill : float
        Share of the range the gain is set to fill by 4 rms [-].
    noise : bool
        ``False``: no noise, no hum, no quantization (the exact reference).

    Returns
    -------
    array, shape (..., n_samples // decimation)
        The reading in physical units, at ``fs_sim / decimation``.
    """
    x = np.asarray(x, dtype=float)
    if noise and not transducer.hum_v and decimation > 1 and x.ndim >= 2 and x.size and compiled():
        v = _noisy_decimated(x, transducer, rng, decimation)
    else:
        # each step rounds as v = s x, v = v + sigma n, v = v + hum did, but in place;
        # np.multiply keeps the memory layout of x, which decimate reads without a copy
        v = np.multiply(x, transducer.sensitivity)
        if noise:
            n = rng.standard_normal(v.shape)
            n *= transducer.noise_v
            v += n
            del n
            if transducer.hum_v:
                t = np.arange(v.shape[-1]) / fs_sim
                v += transducer.hum_v * np.sin(2 * np.pi * 60.0 * t + rng.uniform(0, 2 * np.pi))
        v = decimate(v, decimation) if decimation > 1 else v
    # AC coupling: the static part (gravity in the accelerometer, the stinger's
    # preload in the load cell) carries no vibration and would swamp the ADC
    # (in place on the fresh array v, each operation rounding as the expression
    # round(clip(v gain) / lsb) lsb / gain / sensitivity does)
    v -= v.mean(axis=-1, keepdims=True)
    if noise:
        rms = np.sqrt(np.mean(v**2, axis=-1, keepdims=True))
        gain = fill * full_scale_v / np.maximum(4 * rms, 1e-30)
        lsb = 2 * full_scale_v / 2**bits
        v *= gain
        np.clip(v, -full_scale_v, full_scale_v, out=v)
        v /= lsb
        np.round(v, out=v)
        v *= lsb
        v /= gain
    v /= transducer.sensitivity
    return v


def _noisy_decimated(
    x: np.ndarray, transducer: Transducer, rng: np.random.Generator, decimation: int
) -> np.ndarray:
    """``decimate(s x + sigma n)`` one block ``x[i]`` at a time (no hum).

    The noise is drawn block after block in C order, the very numbers and
    sequence of one ``rng.standard_normal(x.shape)``, and each block's sum is
    formed time-major in one compiled pass: the same result, bit for bit, as
    the whole-array path of :func:`acquire`, without its full-size temporaries.
    """
    n_samples = x.shape[-1]
    out = np.empty((*x.shape[:-1], -(-n_samples // decimation)))
    # buffers reused block after block: fresh pages cost as much as the arithmetic
    noise = np.empty(x.shape[1:])
    v = np.empty((n_samples, noise.size // n_samples))
    for i in range(x.shape[0]):
        rng.standard_normal(out=noise)
        rows = x[i].reshape(-1, n_samples)
        s = scaled_sum(
            rows, transducer.sensitivity, noise.reshape(-1, n_samples), transducer.noise_v, v
        )
        out[i] = decimate(s[None], decimation).reshape(out.shape[1:])
    return out
