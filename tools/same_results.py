"""Check "no result changes": the same inputs give the same files on two source trees.

Run:  python tools/same_results.py BASE_TREE [NEW_TREE] [--sizes 1000,10000] [--no-static]

``BASE_TREE`` is a checkout of the reference commit (e.g. ``git archive f5073ef | tar -x -C
/tmp/base``), ``NEW_TREE`` defaults to this repository. The inputs are written once, by
``NEW_TREE``'s generators, into a temporary folder; every case then runs ``calbench`` in a
fresh interpreter with ``PYTHONPATH`` set to each tree in turn, and every output file is
compared byte for byte. Where two files differ, the numbers in them are compared and the
largest relative difference printed (the rule allows last-bit differences that depend on
summation order within 1e-12 relative; anything else is a failure). Exit status 0 when
every file is identical or within 1e-12, 1 otherwise.

Cases: the shipped A4 example (with its held-out file and ``--write-model``), the example
with 2 and with 30 points moved by 0.5 in (the outlier screen excludes them), Huber's
loss, a declared noise (whitening), numeric derivatives, ``--keep-outliers``, random
A4 problems of ``--sizes`` postures, and ``calbench static`` (runs I-IV and the nine
cases of Table 2.1, each with the outlier screen).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["compare_files", "main"]

#: files that record wall-clock times (they differ between any two runs)
WALL_CLOCK = ("timing.json",)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "bench" / "examples" / "a4"
#: numbers in text files: compared one by one when the bytes differ
_NUMBER = re.compile(rb"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?|NaN|-?Infinity|nan|-?inf")


def _write_dirty(folder: Path, n_bad: int) -> Path:
    sys.path.insert(0, str(ROOT))
    from calib.io import read_measurements, read_model, write_measurements
    from calib.static.measurements import MeasurementSet
    from calib.units import INCH

    model = read_model(EXAMPLE / "model.toml")
    data = read_measurements(EXAMPLE / "data.csv", model)
    rng = np.random.default_rng(1)
    idx = np.sort(rng.choice(len(data), n_bad, replace=False))
    d = rng.standard_normal((n_bad, 3))
    pos = data.position.copy()
    pos[idx] += 0.5 * INCH * d / np.linalg.norm(d, axis=1)[:, None]
    dirty = MeasurementSet(data.posture, data.site, data.readings, pos, source=data.source)
    path = folder / f"dirty{n_bad}.csv"
    write_measurements(dirty, model, path)
    return path


def _cases(folder: Path, sizes: list[int], static: bool) -> dict[str, list[str]]:
    model, data, hold = (str(EXAMPLE / f) for f in ("model.toml", "data.csv", "holdout.csv"))
    cases = {
        "example": ["calibrate", model, data, "--holdout", hold, "--write-model", "M.toml"],
        "example, 2 gross": ["calibrate", model, str(_write_dirty(folder, 2))],
        "example, 30 gross": ["calibrate", model, str(_write_dirty(folder, 30))],
        "example, huber": ["calibrate", model, data, "--loss", "huber"],
        "example, noise": [
            "calibrate",
            model,
            data,
            "--sigma-position",
            "0.001",
            "--sigma-joints",
            "0.0005,0.0005,0.001,0.0005",
        ],
        "example, numeric": ["calibrate", model, data, "--jacobian", "numeric"],
        "example, 2 gross kept": [
            "calibrate",
            model,
            str(folder / "dirty2.csv"),
            "--keep-outliers",
        ],
    }
    for n in sizes:
        sub = folder / f"p{n}"
        writer = str(ROOT / "benchmarks" / "bench_calibrate_floor.py")
        subprocess.run(
            [sys.executable, writer, "--write", str(n), str(sub)],
            check=True,
            env=dict(os.environ, PYTHONPATH=str(ROOT)),
        )
        cases[f"{n} postures"] = ["calibrate", str(sub / "model.toml"), str(sub / "data.csv")]
    if static:
        cases["calbench static"] = ["static", "--out", "static", "--quiet"]
    return cases


def _numbers(b: bytes) -> list[bytes]:
    return _NUMBER.findall(b)


def compare_files(a: Path, b: Path) -> tuple[bool, float, str]:
    """Whether two files are identical, else the largest relative difference of their numbers.

    Parameters
    ----------
    a, b : Path
        The files.

    Returns
    -------
    same : bool
        Byte for byte identical.
    rel : float
        Largest ``|x - y| / max(|x|, |y|)`` over the numbers of the two files
        (0 when identical; inf when their text outside the numbers differs).
    what : str
        Where the largest difference is, in words.
    """
    A, B = a.read_bytes(), b.read_bytes()
    if A == B:
        return True, 0.0, ""
    if a.suffix in (".png", ".npz", ".sqlite"):
        return False, float("inf"), "binary file differs"
    if _NUMBER.sub(b"#", A) != _NUMBER.sub(b"#", B):
        return False, float("inf"), "text outside the numbers differs"
    worst, where = 0.0, ""
    for k, (x, y) in enumerate(zip(_numbers(A), _numbers(B), strict=True)):
        if x == y:
            continue
        fx, fy = float(x), float(y)
        rel = abs(fx - fy) / max(abs(fx), abs(fy))
        if rel > worst:
            worst, where = rel, f"number {k}: {x.decode()} vs {y.decode()}"
    return False, worst, where


def _run(tree: Path, argv: list[str], cwd: Path) -> int:
    env = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "bench", *argv]
    if argv[0] == "calibrate":
        cmd += ["--out", "RESULT.json", "--quiet"]
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True)
    (cwd / "stdout.txt").write_bytes(proc.stdout)
    (cwd / "stderr.txt").write_bytes(proc.stderr)
    return proc.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path, help="source tree of the reference commit")
    ap.add_argument("new", type=Path, nargs="?", default=ROOT, help="default this repository")
    ap.add_argument("--sizes", default="1000,10000", help="random A4 postures (default 1000,10000)")
    ap.add_argument("--no-static", action="store_true", help="skip calbench static")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s]
    ok = True
    with tempfile.TemporaryDirectory(prefix="same-results-") as tmp:
        folder = Path(tmp)
        for name, argv in _cases(folder, sizes, not args.no_static).items():
            outs = []
            for side, tree in (("base", args.base), ("new", args.new)):
                cwd = folder / re.sub(r"\W+", "_", name) / side
                cwd.mkdir(parents=True)
                outs.append((cwd, _run(tree.resolve(), argv, cwd)))
            (ca, ra), (cb, rb) = outs
            files = sorted(p.relative_to(ca) for p in ca.rglob("*") if p.is_file())
            others = sorted(p.relative_to(cb) for p in cb.rglob("*") if p.is_file())
            lines, worst = [], 0.0
            if ra != rb or files != others:
                ok = False
                lines.append(f"    exit {ra} vs {rb}; files {files} vs {others}")
            for rel in files:
                if rel.name in WALL_CLOCK or not (cb / rel).exists():
                    continue
                same, d, where = compare_files(ca / rel, cb / rel)
                if not same:
                    worst = max(worst, d)
                    lines.append(f"    {rel}: max relative difference {d:.3g} ({where})")
            verdict = "within 1e-12" if worst <= 1e-12 else "DIFFERS"
            verdict = "identical" if not lines else verdict
            if verdict == "DIFFERS" or (ra != rb or files != others):
                ok = False
            print(f"{name:24s} {len(files):3d} files, exit {ra}: {verdict}")
            for line in lines:
                print(line)
            sys.stdout.flush()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
