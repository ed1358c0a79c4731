"""Benchmark: whole-process cost of ``import calib`` against ``import numpy, scipy.linalg``.

Run:  python benchmarks/bench_import.py [--repeat N]

Each statement runs in a fresh interpreter (``python -c ...``), the
statements interleaved round by round so that a busy machine slows them
alike; the figure per statement is the median wall time over ``N`` rounds
(the minimum is printed too). The target of issue 9 is ``import calib`` <=
1.5x the baseline, without mujoco, matplotlib or scipy.stats. The typical
first line of a library user (``from calib import read_model, identify``)
is timed as well: it imports what an identification needs (the quantiles come
from scipy.special, never scipy.stats), so it is reported, not bounded. Run from the
repository root or with calbench installed; ``python -X importtime -c
"import calib"`` shows where the time goes.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

__all__ = ["STATEMENTS", "main", "time_statements"]

#: label -> statement timed in a fresh interpreter
STATEMENTS = {
    "python (nothing)": "pass",
    "import numpy, scipy.linalg": "import numpy, scipy.linalg",
    "import calib": "import calib",
    "from calib import read_model, identify": "from calib import read_model, identify",
    "import bench.cli.main (calbench --help)": "import bench.cli.main",
}
BASELINE, TARGET = "import numpy, scipy.linalg", "import calib"
HEAVY = ("mujoco", "matplotlib", "scipy.stats")


def time_statements(repeat: int) -> dict[str, list[float]]:
    """Wall times [s] of each of :data:`STATEMENTS` in a fresh interpreter.

    Parameters
    ----------
    repeat : int
        Rounds; each round runs every statement once, in order.

    Returns
    -------
    dict
        Label -> list of ``repeat`` wall times [s].
    """
    times: dict[str, list[float]] = {k: [] for k in STATEMENTS}
    for _ in range(repeat):
        for label, code in STATEMENTS.items():
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            times[label].append(time.perf_counter() - t0)
    return times


def heavy_modules(code: str) -> list[str]:
    """Which of :data:`HEAVY` are loaded after ``code`` runs in a fresh interpreter."""
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True)
    return out.stdout.split()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=20, help="rounds (default 20)")
    args = ap.parse_args()
    subprocess.run([sys.executable, "-c", "import calib, numpy, scipy.linalg"], check=True)  # warm
    times = time_statements(args.repeat)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"{'statement':42s} {'median':>9s} {'min':>9s} {'/ baseline':>11s}  heavy modules")
    for label, code in STATEMENTS.items():
        heavy = ", ".join(heavy_modules(code)) or "none"
        print(
            f"{label:42s} {med[label] * 1e3:7.1f}ms {min(times[label]) * 1e3:7.1f}ms "
            f"{med[label] / med[BASELINE]:10.2f}x  {heavy}"
        )
    print(f"ratio import calib / import numpy, scipy.linalg: {med[TARGET] / med[BASELINE]:.2f}")


if __name__ == "__main__":
    main()
