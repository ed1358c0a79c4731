"""FRFs from shaker tests: estimation, FRF forms, filtering, UFF dataset 58 files.

- :mod:`calib.frf.estimate`: H1/H2/Hv from one record (:func:`estimate_frf`),
  the :class:`FRFEstimate` record;
- :mod:`calib.frf.robust`: several multisine realizations, noise and
  nonlinear distortion (:func:`estimate_frf_realizations`);
- :mod:`calib.frf.averaging`: spectra conventions, periodic and Welch averaging;
- :mod:`calib.frf.forms`: receptance, mobility, inertance (:func:`convert_frf`);
- :mod:`calib.frf.filters`: zero-phase anti-alias low-pass and decimation;
- :mod:`calib.frf.uff58`: UFF dataset 58 reading and writing.

numpy only at import; scipy.signal is loaded by the functions that need it.
"""

from .averaging import ESTIMATORS, EXCITED_REL_POWER
from .estimate import FRFEstimate, estimate_frf
from .filters import antialias_lowpass, decimate
from .forms import FRF_FORMS, convert_frf
from .robust import NoiseDistortion, estimate_frf_realizations
from .uff58 import UFF58FRF, UFF58Record, read_uff58, read_uff58_records, write_uff58

__all__ = [
    "ESTIMATORS",
    "EXCITED_REL_POWER",
    "FRF_FORMS",
    "UFF58FRF",
    "FRFEstimate",
    "NoiseDistortion",
    "UFF58Record",
    "antialias_lowpass",
    "convert_frf",
    "decimate",
    "estimate_frf",
    "estimate_frf_realizations",
    "read_uff58",
    "read_uff58_records",
    "write_uff58",
]
