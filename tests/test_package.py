"""Package contracts: calib needs no MuJoCo and imports light; the facades export what they
name; package data ship; one code version; files are written atomically as normal files."""

from __future__ import annotations

import fnmatch
import importlib
import json
import os
import pkgutil
import re
import subprocess
import sys
import tomllib
from functools import partial
from importlib import metadata, resources
from pathlib import Path

import pytest

import calib
from bench.examples import A4_EXAMPLE_DIR
from bench.robot.mjcf import A4_MJCF
from calib.io import atomic_output, atomic_write_bytes, atomic_write_text
from calib.version import code_version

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


def _fresh(code: str) -> str:
    """stdout of ``code`` run in a fresh interpreter on this tree."""
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        check=True,
    )
    return out.stdout.strip()


HEAVY = ("mujoco", "matplotlib", "scipy.stats")


def test_import_calib_is_light():
    """The facade is lazy: no sub-module, no heavy module (timing: benchmarks/bench_import.py)."""
    code = (
        "import sys, calib\n"
        f"print(sorted(m for m in sys.modules if m in {HEAVY!r} or m.startswith('calib.')))\n"
    )
    assert _fresh(code) == "[]"


def test_calbench_help_is_light():
    code = f"import sys, bench.cli.main\nprint([m for m in {HEAVY!r} if m in sys.modules])\n"
    assert _fresh(code) == "[]"


def test_lazy_facade_names_resolve_to_their_modules():
    assert sorted(calib.__all__) == sorted(calib._EXPORTS)
    for name, module in calib._EXPORTS.items():
        assert getattr(calib, name) is getattr(importlib.import_module(module), name), name
    assert set(calib.__all__) <= set(dir(calib))
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        calib.not_a_name  # noqa: B018


def _sources():
    for pkg in ("calib", "bench"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            yield path, path.read_text(encoding="utf-8").splitlines()


def test_one_code_version():
    assert code_version() == metadata.version("calbench")
    others = [
        f"{path.relative_to(ROOT)}:{i + 1}"
        for path, lines in _sources()
        for i, line in enumerate(lines)
        if ("def code_version" in line or "metadata.version(" in line)
        and path != ROOT / "calib" / "version.py"
    ]
    assert others == [], "code_version defined or computed outside calib/version.py"


#: calls that write a file; each must go through calib.io.atomic
_WRITES = re.compile(
    r"\.write_text\(|\.write_bytes\(|open\([^)]*[\"'][wax]b?[\"']|savefig\(|np\.savez|mkstemp"
)


def test_every_file_is_written_through_the_atomic_writer():
    bypass = []
    for path, lines in _sources():
        if path == ROOT / "calib" / "io" / "atomic.py":
            continue
        for i, line in enumerate(lines):
            code = line.split("#", 1)[0]
            if _WRITES.search(code) and not any(
                "atomic_output" in prev for prev in lines[max(0, i - 3) : i + 1]
            ):
                bypass.append(f"{path.relative_to(ROOT)}:{i + 1}: {line.strip()}")
    assert bypass == [], "\n".join(bypass)


def test_package_data_is_inside_the_packages():
    """The MJCF model and the example ship in the wheel (pyproject package-data globs)."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        package_data = tomllib.load(f)["tool"]["setuptools"]["package-data"]
    for path, package in (
        (A4_MJCF, "bench.robot"),
        (A4_EXAMPLE_DIR / "model.toml", "bench.examples"),
    ):
        assert path.is_file(), path
        base = Path(str(resources.files(package)))
        rel = path.relative_to(base).as_posix()
        assert any(fnmatch.fnmatch(rel, g) for g in package_data[package]), rel
    shipped = {p.name for p in A4_EXAMPLE_DIR.iterdir() if p.is_file()}
    assert shipped == {
        "model.toml",
        "truth.toml",
        "data.csv",
        "holdout.csv",
        "truth.json",
        "make_data.py",
    }
    for name in shipped:
        rel = f"a4/{name}"
        assert any(fnmatch.fnmatch(rel, g) for g in package_data["bench.examples"]), rel
    assert not (ROOT / "mjcf").exists() and not (ROOT / "examples").exists()


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


@pytest.mark.usefixtures("umask_022")
def test_mjcf_writer_writes_a_normal_file(tmp_path):
    from bench.robot.a4 import a4_nominal
    from bench.robot.mjcf_write import write_mjcf

    path = write_mjcf(a4_nominal(), tmp_path / "a4.xml")
    assert path.stat().st_mode & 0o777 == 0o644  # 0o666 minus the umask, not mkstemp's 0o600
    assert os.listdir(tmp_path) == ["a4.xml"]
    path.chmod(0o640)
    write_mjcf(a4_nominal(), path)
    assert path.stat().st_mode & 0o777 == 0o640  # an existing file keeps its mode


@pytest.mark.usefixtures("umask_022")
def test_atomic_writers_make_normal_files(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "x\n")
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    with atomic_output(tmp_path / "c.npz") as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".npz"
        tmp.write_bytes(b"npz")
    for name in ("a.txt", "b.bin", "c.npz"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644, name
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.bin", "c.npz"]
    with pytest.raises(RuntimeError), atomic_output(tmp_path / "c.npz") as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError
    assert (tmp_path / "c.npz").read_bytes() == b"npz"
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.bin", "c.npz"]
    atomic_write_text(tmp_path / "a.txt", "1\n2\n", newline="\r\n")
    assert (tmp_path / "a.txt").read_bytes() == b"1\r\n2\r\n"


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    setup = ".venv/bin/pip install -e . && .venv/bin/calbench run"
    test = ".venv/bin/pip install -e '.[dev]' && .venv/bin/python -m pytest"
    for command in (setup, test):
        assert f"python3 -m venv .venv && {command}\n" in readme, command
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert ci[-1] == f"python3 -m venv .venv && {test}"


def test_the_packaged_example_through_the_cli(tmp_path, capsys):
    """``calbench example`` writes the shipped files; ``calibrate`` runs on them."""
    from bench.cli.main import main

    out = tmp_path / "a4"
    assert main(["example", "--out", str(out)]) == 0
    for name in ("model.toml", "data.csv", "holdout.csv", "truth.toml"):
        assert (out / name).read_bytes() == (A4_EXAMPLE_DIR / name).read_bytes(), name
    result = tmp_path / "R.json"
    argv = ["calibrate", str(out / "model.toml"), str(out / "data.csv"), "--out", str(result)]
    assert main([*argv, "--holdout", str(out / "holdout.csv"), "--quiet"]) == 0
    record = json.loads(result.read_text(encoding="utf-8"))
    assert record["converged"] and record["code_version"] == code_version()
    assert record["holdout"]["rms_after"] < record["holdout"]["rms_before"] / 50
    capsys.readouterr()


@pytest.mark.slow
def test_a_non_editable_install_runs_from_another_folder(tmp_path):
    """Build a wheel, install it into a fresh venv, run static and calibrate outside the tree."""
    venv, dist, work = tmp_path / "venv", tmp_path / "dist", tmp_path / "work"
    work.mkdir()
    # without PYTHONPATH: a source tree on it (with its egg-info) would make pip think
    # calbench is installed already and skip the wheel
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = partial(subprocess.run, check=True, capture_output=True, text=True, timeout=900, env=env)
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(ROOT), "-w", str(dist)])
    (wheel,) = dist.glob("calbench-*.whl")
    run([sys.executable, "-m", "venv", str(venv)])
    run([str(venv / "bin" / "pip"), "install", "-q", str(wheel)])
    calbench = str(venv / "bin" / "calbench")
    cli = partial(run, cwd=work)
    cli([calbench, "static", "--out", "s1", "--quiet"])
    assert (work / "s1" / "run-I" / "result.json").is_file()
    umask = os.umask(0)
    os.umask(umask)
    assert (work / "s1" / "calibrated-run-I.xml").stat().st_mode & 0o777 == 0o666 & ~umask
    cli([calbench, "example", "--out", "ex"])
    cli([calbench, "calibrate", "ex/model.toml", "ex/data.csv", "--out", "r.json", "--quiet"])
    assert json.loads((work / "r.json").read_text(encoding="utf-8"))["converged"]
    where = cli([str(venv / "bin" / "python"), "-c", "import bench; print(bench.__file__)"])
    assert str(ROOT) not in where.stdout


#: calib's sub-packages from the bottom layer up (docs/design.md, "Layers"): each may
#: import only those before it (and the modules units, errors, validation, version)
LAYERS = ("kinematics", "static", "io", "frf", "modal", "vibration", "history")
_CALIB_IMPORT = re.compile(r"^\s*(?:from|import) calib\.([a-z_]+)", re.M)


def test_calib_layers_import_downwards_only():
    upward = []
    for rank, layer in enumerate(LAYERS):
        for path in sorted((ROOT / "calib" / layer).rglob("*.py")):
            for target in _CALIB_IMPORT.findall(path.read_text(encoding="utf-8")):
                if target in LAYERS and LAYERS.index(target) > rank:
                    upward.append(f"{path.relative_to(ROOT)} imports calib.{target}")
    assert upward == []


def test_bench_is_never_imported_by_calib():
    found = [
        f"{path.relative_to(ROOT)}:{i + 1}"
        for path in sorted((ROOT / "calib").rglob("*.py"))
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines())
        if re.match(r"\s*(from|import) bench\b", line)
    ]
    assert found == []
