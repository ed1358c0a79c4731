"""Benchmark: the full virtual static campaign (preliminary runs, runs I-IV, 36 postures).

Run:  python benchmarks/bench_static.py [--scenario full|geometry] [--repeat N]

Reports the wall time of ``bench.static.campaign.run_static_campaign`` with
the default settings (all nine Table 2.1 cases plus the automatic base set
per run) and its split between MuJoCo with the instruments (building models,
static equilibria, kinematics, CMA readings) and identification, as the
campaign records them; the rest is file writing and figures.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from bench.static.campaign import StaticCampaignConfig, run_static_campaign


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", choices=("full", "geometry"), default="full")
    ap.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    args = ap.parse_args()
    best = None
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = run_static_campaign(StaticCampaignConfig(scenario=args.scenario), tmp)
            wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, s.timing)
    wall, t = best
    other = wall - t["mujoco_s"] - t["identification_s"]
    print(f"static campaign ({args.scenario}): {wall:.2f} s wall, best of {args.repeat}")
    print(f"  MuJoCo and instruments {t['mujoco_s']:.2f} s ({100 * t['mujoco_s'] / wall:.0f} %)")
    print(
        f"  identification         {t['identification_s']:.2f} s "
        f"({100 * t['identification_s'] / wall:.0f} %)"
    )
    print(f"  files and figures      {other:.2f} s ({100 * other / wall:.0f} %)")


if __name__ == "__main__":
    main()
