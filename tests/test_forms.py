"""FRF forms (calib.frf.forms) against the analytic FRFs of a single-DOF oscillator.

A mass m on a spring k with a viscous damper c, driven by a force, has the
receptance ``X/F = 1 / (k - m w^2 + j c w)`` [m/N], the mobility
``j w X/F`` [(m/s)/N] and the inertance ``-w^2 X/F`` [(m/s^2)/N]. Each
conversion of one analytic form must give the other analytic form, so a sign
error or a wrong power of ``w`` fails here.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from calib.errors import CalibInputError
from calib.frf.forms import FRF_FORMS, check_form, convert_frf, form_power

M, K, C = 2.0, 8.0e4, 12.0  # [kg], [N/m], [N s/m]: f_n = 31.8 Hz, zeta = 1.5 %
FREQ = np.linspace(0.0, 100.0, 801)  # [Hz], with the DC line


def sdof(freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """Analytic receptance, mobility and inertance of the oscillator, shape (n_freq,)."""
    w = 2 * np.pi * freq_hz
    rec = 1.0 / (K - M * w**2 + 1j * C * w)
    return {"receptance": rec, "mobility": 1j * w * rec, "inertance": -(w**2) * rec}


EXACT = sdof(FREQ)


@pytest.mark.parametrize("src", FRF_FORMS)
@pytest.mark.parametrize("dst", FRF_FORMS)
def test_every_conversion_of_the_sdof_frf_is_the_analytic_one(src, dst):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division warning at 0 Hz
        got = convert_frf(EXACT[src], FREQ, from_form=src, to_form=dst)
    assert got.dtype == complex and got.shape == FREQ.shape
    np.testing.assert_allclose(got[1:], EXACT[dst][1:], rtol=1e-13)
    if form_power(dst) < form_power(src):  # divided by j w: undefined at DC
        assert np.isnan(got[0])
    else:
        np.testing.assert_allclose(got[0], EXACT[dst][0], atol=1e-300)


def test_round_trips_and_physical_limits():
    ine = EXACT["inertance"]
    mob = convert_frf(ine, FREQ, from_form="inertance", to_form="mobility")
    rec = convert_frf(mob, FREQ, from_form="mobility", to_form="receptance")
    back = convert_frf(rec, FREQ, from_form="receptance", to_form="inertance")
    np.testing.assert_allclose(back[1:], ine[1:], rtol=1e-14)
    # static compliance 1/k below the resonance, mass line -1/m... +1/m above it
    np.testing.assert_allclose(rec[1].real, 1 / K, rtol=1e-3)
    far = sdof(np.array([1e5]))
    np.testing.assert_allclose(far["inertance"].real, 1 / M, rtol=1e-6)
    hi = convert_frf(far["inertance"], np.array([1e5]), from_form="inertance", to_form="receptance")
    np.testing.assert_allclose(hi.real, -1 / (M * (2 * np.pi * 1e5) ** 2), rtol=1e-6)
    # at resonance the mobility is real and positive: 1 / c
    fn = np.sqrt(K / M) / (2 * np.pi)
    at = sdof(np.array([fn]))
    m = convert_frf(at["receptance"], np.array([fn]), from_form="receptance", to_form="mobility")
    np.testing.assert_allclose(m, 1 / C, rtol=1e-12)


def test_leading_axes_and_memory_layout_are_kept():
    H = np.stack([EXACT["inertance"], 2 * EXACT["inertance"]])  # (2, n_freq)
    got = convert_frf(H.T.copy().T, FREQ, from_form="inertance", to_form="receptance")
    assert got.shape == (2, FREQ.size) and got.flags.f_contiguous
    np.testing.assert_allclose(got[1, 1:], 2 * EXACT["receptance"][1:], rtol=1e-13)
    real = convert_frf(np.ones(3), [1.0, 2.0, 3.0], from_form="receptance", to_form="receptance")
    assert real.dtype == complex


def test_bad_forms_and_shapes():
    assert [form_power(f) for f in FRF_FORMS] == [0, 1, 2]
    assert check_form("mobility") == "mobility"
    with pytest.raises(CalibInputError, match="frf_form: expected one of receptance, mobility"):
        check_form("accelerance")
    with pytest.raises(CalibInputError, match="to_form"):
        convert_frf(EXACT["inertance"], FREQ, from_form="inertance", to_form="compliance")
    with pytest.raises(CalibInputError, match="from_form"):
        convert_frf(EXACT["inertance"], FREQ, from_form=None, to_form="mobility")
    with pytest.raises(CalibInputError, match="H: expected the last axis"):
        convert_frf(EXACT["inertance"][:-1], FREQ, from_form="inertance", to_form="mobility")
    with pytest.raises(CalibInputError, match="freq_hz"):
        convert_frf(np.ones(2), [0.0, np.nan], from_form="inertance", to_form="mobility")
