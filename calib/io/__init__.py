"""File formats: model TOML, measurements CSV, RESULT.json, and the atomic writer.

Units are converted here, once: files carry the unit they declare; everything
returned is SI (m, rad).

Modules: :mod:`~calib.io.model_toml` (``calbench-model/1``),
:mod:`~calib.io.measurements_csv` (and :mod:`~calib.io.measurements_write`),
:mod:`~calib.io.measurements_table` (one row per posture), :mod:`~calib.io.result_json`,
:mod:`~calib.io.atomic` (the one atomic writer), :mod:`~calib.io.text`
(reading) and :mod:`~calib.io.plausibility` (the bounds every reader checks
values against); the exact decimal conversion is in :mod:`calib.units`.
"""

from calib.io.atomic import atomic_output, atomic_write_bytes, atomic_write_text
from calib.io.measurements_csv import read_measurements
from calib.io.measurements_table import read_measurement_table, write_measurement_table
from calib.io.measurements_write import measurements_to_csv, write_measurements
from calib.io.model_toml import MODEL_FORMAT, model_to_toml, read_model, write_model
from calib.io.result_json import write_json
from calib.units import file_value

__all__ = [
    "MODEL_FORMAT",
    "atomic_output",
    "atomic_write_bytes",
    "atomic_write_text",
    "file_value",
    "measurements_to_csv",
    "model_to_toml",
    "read_measurement_table",
    "read_measurements",
    "read_model",
    "write_json",
    "write_measurement_table",
    "write_measurements",
    "write_model",
]
