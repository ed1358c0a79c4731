"""File formats: model TOML, measurements CSV, RESULT.json, and the atomic writer.

Units are converted here, once: files carry the unit they declare; everything
returned is SI (m, rad).
"""

from calib.io.files import (
    atomic_output,
    atomic_write_text,
    file_value,
    measurements_to_csv,
    model_to_toml,
    read_measurements,
    read_model,
    write_json,
    write_measurements,
    write_model,
)

__all__ = [
    "atomic_output",
    "atomic_write_text",
    "file_value",
    "measurements_to_csv",
    "model_to_toml",
    "read_measurements",
    "read_model",
    "write_json",
    "write_measurements",
    "write_model",
]
