"""Deprecated alias of :mod:`calib.io` (the module before the split); import from ``calib.io``.

Kept only so that code written against ``calib.io.files`` keeps working while
the branches of the issue-9 redesign are merged; remove once nothing imports it.
"""

from calib.io import (
    MODEL_FORMAT,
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
    "MODEL_FORMAT",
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
