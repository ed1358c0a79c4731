"""calib type-checks clean with mypy (the configuration in pyproject.toml) and ships py.typed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_calib_ships_py_typed():
    assert (ROOT / "calib" / "py.typed").is_file()


def test_mypy_is_clean_on_calib():
    pytest.importorskip("mypy", reason="mypy is a dev dependency: pip install -e '.[dev]'")
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-error-summary", "--cache-dir", "/tmp/calbench-mypy"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stdout + out.stderr
