"""JSON result files (RESULT.json, truth.json, summary.json ...), written atomically."""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from .atomic import atomic_write_text

__all__ = ["json_text", "write_json"]

_Path = str | os.PathLike


def _plain(obj: Any, where: str) -> Any:
    """``obj`` with numpy values turned into Python ones; ValueError on NaN or inf."""
    if isinstance(obj, np.ndarray | np.generic):
        obj = obj.tolist()
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"write_json: {obj} at {where}; JSON has no NaN/inf (use None)")
    if isinstance(obj, dict):
        return {_plain(k, where): _plain(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    return obj


def write_json(obj: Any, path: _Path) -> None:
    """Write ``obj`` as JSON (indent 2) to ``path`` atomically.

    numpy scalars and arrays become numbers and lists. NaN and inf are not
    valid JSON: the caller must turn them into ``None``.

    Parameters
    ----------
    obj : dict, list or scalar
        JSON-able data; numpy values allowed.
    path : str or path-like
        The JSON file (replaced whole, or left as it was on failure).

    Raises
    ------
    ValueError
        On NaN or inf, naming the place (e.g. ``$['rms'][2]``).
    """
    atomic_write_text(path, json_text(obj))


def json_text(obj: Any) -> str:
    """The text :func:`write_json` writes: JSON with indent 2 and a final newline.

    Parameters
    ----------
    obj : dict, list or scalar
        JSON-able data; numpy values allowed.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        On NaN or inf, naming the place.
    """
    return json.dumps(_plain(obj, "$"), indent=2, allow_nan=False) + "\n"
