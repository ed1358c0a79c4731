"""Package contracts: calib needs no MuJoCo; the facades export what they name."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import calib

ROOT = Path(__file__).resolve().parents[1]


def test_calib_never_imports_mujoco():
    code = (
        "import importlib, pkgutil, sys, calib\n"
        "for m in pkgutil.walk_packages(calib.__path__, 'calib.'):\n"
        "    importlib.import_module(m.name)\n"
        "print('mujoco' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(ROOT)},
        check=True,
    )
    assert out.stdout.strip() == "False"


def test_every_exported_name_exists():
    for name in calib.__all__:
        assert hasattr(calib, name), name
    for m in pkgutil.walk_packages(calib.__path__, "calib."):
        mod = importlib.import_module(m.name)
        for name in getattr(mod, "__all__", ()):
            assert hasattr(mod, name), f"{m.name}.{name}"
