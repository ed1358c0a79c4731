"""Benchmark: gross outliers, the default (left out, fit repeated) against the alternatives.

Run:  python benchmarks/bench_outliers.py

Data: the shipped A4 example (108 points, 0.001 in CMA noise) with 2 or 30
points moved by 0.5 in in random directions (seed 1), and the SCARA campaign
of ``tests/test_sites.py`` (120 points, mm, 0.025 mm noise, sites estimated)
with two points moved by 0.5 mm (seed 2). Figures: held-out RMS position
error of the default, of least squares over every point (``keep_outliers``),
of Huber and of Cauchy, each as a ratio to the clean fit's; and the time of
the default as a ratio to ``keep_outliers`` (the screen's cost) on clean data,
on two gross errors, and on two gross errors with a declared noise (as in the
static campaign of ``calbench run``), measured in the same process.
docs/outliers.md quotes the table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calib.io import read_measurements, read_model  # noqa: E402
from calib.static.identify import identify  # noqa: E402
from calib.static.noise import NoiseModel  # noqa: E402
from calib.static.results import position_errors  # noqa: E402
from tests.test_outliers import DATA, HOLDOUT, IN, MODEL, corrupt  # noqa: E402
from tests.test_sites import SIGMA, campaign  # noqa: E402

VARIANTS = (
    ("default", {}),
    ("least squares", {"keep_outliers": True}),
    ("huber", {"loss": "huber", "keep_outliers": True}),
    ("cauchy", {"loss": "cauchy", "keep_outliers": True}),
)


def _rms(model, held) -> float:
    return float(np.sqrt(np.mean(position_errors(model, held) ** 2)))


def _row(label, nominal, clean, dirty, held, unit, factor) -> str:
    ref = _rms(identify(nominal, clean).model, held)
    cells = [f"{label}", f"{ref / factor:.5g} {unit}"]
    for _name, kw in VARIANTS:
        r = _rms(identify(nominal, dirty, **kw).model, held)
        cells.append(f"{r / factor:.5g} {unit} ({r / ref:.2f}x)")
    return "| " + " | ".join(cells) + " |"


def _best(f, repeat: int = 7) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    model = read_model(MODEL)
    data, held = read_measurements(DATA, model), read_measurements(HOLDOUT, model)
    print("| data | clean fit | " + " | ".join(n for n, _ in VARIANTS) + " |")
    print("| --- " * (2 + len(VARIANTS)) + "|")
    for n in (2, 30):
        dirty, _ = corrupt(data, n, 0.5 * IN)
        print(_row(f"A4, {n} of {len(data)} gross", model, data, dirty, held, "in", IN))
    nominal, _truth, sdata, sheld = campaign(6, SIGMA)
    sdirty, _ = corrupt(sdata, 2, 0.5e-3, seed=2)
    print(_row(f"SCARA, 2 of {len(sdata)} gross", nominal, sdata, sdirty, sheld, "mm", 1e-3))
    identify(model, data)  # warm caches
    print()
    dirty2, _ = corrupt(data, 2, 0.5 * IN)
    noise = NoiseModel(position=0.001 * IN, joints=np.array([2e-5, 2e-5, 1e-7, 2e-5]))
    for label, d, kw in (
        ("clean A4 example", data, {}),
        ("A4, 2 of 108 gross", dirty2, {}),
        ("A4, 2 of 108 gross, declared noise", dirty2, {"noise": noise}),
    ):
        t_default = _best(lambda d=d, kw=kw: identify(model, d, **kw))
        t_keep = _best(lambda d=d, kw=kw: identify(model, d, keep_outliers=True, **kw))
        print(
            f"{label}: default {1e3 * t_default:.0f} ms, keep_outliers "
            f"{1e3 * t_keep:.0f} ms ({t_default / t_keep:.2f}x)"
        )


if __name__ == "__main__":
    main()
