"""Modal identification side by side: calbench against sdypy-EMA on the same FRFs.

For each seed, the modal test of ``calbench modal`` (two references, shaker
orientations D and C, 60 inertances each) is simulated once (or read from
a folder of earlier outputs), and both tools identify the modes of 5-100 Hz
from the very same FRFs, in the same process:

- calbench: :func:`bench.vibration.modal_test.identify_modes`
  (poly-reference LSCF, automatic stabilization-diagram selection, LSFD,
  pole refinement), which knows nothing of the truth;
- sdypy-EMA: ``EMA.Model`` (LSCF, accelerance) on all 120 FRFs stacked (its
  LSCF is single-reference; the poles are common), same band and highest
  order; it has no automatic selection, so ``select_closest_poles`` is
  given the model's eigenfrequencies as the approximate frequencies (an
  advantage calbench does not have).

Against the model's eigenvalues (the truth of ``modal.json``): a mode is
found when the nearest identified frequency is within 1 %; reported are the
modes found, the median and largest frequency and damping errors over the
found modes, and the wall time of each identification.

Run: ``.venv/bin/python benchmarks/bench_modal.py [--seeds 1 2 3 4] [--frf-dir DIR]``
(without ``--frf-dir`` the tests are simulated into a temporary folder;
with it, ``DIR/modal-s<seed>.json`` and its ``-frf-<o>.npz`` files are used
when present and written otherwise). Exits with a message (status 0) when
sdypy-EMA is not installed (``pip install sdypy-EMA``, in the dev extra).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

F_FOUND = 0.01  # a mode is found when identified within 1 % of its eigenfrequency


def _load(folder: Path, seed: int):
    from bench.vibration.campaign import run_modal

    rec_path = folder / f"modal-s{seed}.json"
    if not rec_path.exists():
        print(f"seed {seed}: simulating the modal test", file=sys.stderr, flush=True)
        run_modal(rec_path, seed=seed, progress=lambda m: print(f"  {m}", file=sys.stderr))
    rec = json.loads(rec_path.read_text())
    H, f = [], None
    for o in rec["orientations"]:
        d = np.load(folder / f"modal-s{seed}-frf-{o}.npz")
        lines = d["lines"]
        f = d["freq_hz"][lines]
        H.append(d["H"][:, lines])
    fm = np.array(rec["truth_frequencies_hz"])
    zm = np.array(rec["truth_damping_ratio"])
    return f, np.stack(H, axis=1), fm, zm, int(rec["max_order"])


def _score(f_id, z_id, fm, zm):
    f_id, z_id = np.asarray(f_id, float), np.asarray(z_id, float)
    if f_id.size == 0:
        return 0, np.zeros(0), np.zeros(0)
    j = np.argmin(np.abs(f_id[None, :] - fm[:, None]), axis=1)
    ef = f_id[j] / fm - 1
    ez = z_id[j] / zm - 1
    found = np.abs(ef) <= F_FOUND
    return int(found.sum()), np.abs(ef[found]), np.abs(ez[found])


def _sdypy(f, H, fm, max_order):
    from sdypy import EMA

    quiet = contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO())
    with warnings.catch_warnings(), quiet[0], quiet[1]:
        warnings.simplefilter("ignore")
        m = EMA.Model(
            frf=H.reshape(-1, f.size),
            freq=f,
            lower=5,
            upper=100,
            pol_order_high=max_order,
            frf_type="accelerance",
        )
        m.get_poles(show_progress=False)
        m.select_closest_poles(list(fm), f_window=1)
    return np.array(m.nat_freq), np.array(m.nat_xi)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--frf-dir", type=Path, default=None)
    args = ap.parse_args(argv)
    try:
        import sdypy.EMA  # noqa: F401
    except ImportError as exc:
        print(f"bench_modal: skipped, sdypy-EMA is not installed ({exc})")
        return 0
    from bench.vibration.modal_test import identify_modes

    tmp = None
    folder = args.frf_dir
    if folder is None:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    tools = {"calbench": [], "sdypy-EMA": []}
    for seed in args.seeds:
        f, H, fm, zm, max_order = _load(folder, seed)
        t0 = time.perf_counter()
        fit = identify_modes(f, H, max_order=max_order)
        t1 = time.perf_counter()
        fs, zs = _sdypy(f, H, fm, max_order)
        t2 = time.perf_counter()
        for name, (fi, zi, dt) in {
            "calbench": (fit.model.frequencies_hz, fit.model.damping_ratio, t1 - t0),
            "sdypy-EMA": (fs, zs, t2 - t1),
        }.items():
            n, ef, ez = _score(fi, zi, fm, zm)
            tools[name].append((n, fm.size, ef, ez, dt))
            print(
                f"seed {seed}  {name:10s} found {n}/{fm.size}  "
                f"damping error median {100 * np.median(ez):.2f} % max {100 * np.max(ez):.1f} %  "
                f"frequency error median {100 * np.median(ef):.3f} %  {dt:.1f} s"
            )
    print(f"\nseeds {', '.join(map(str, args.seeds))}, all modes pooled:")
    print(
        "| tool | modes found | median freq. error | median damping error | "
        "max damping error | time per seed |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    base = np.median([r[4] for r in tools["calbench"]])
    for name, rows in tools.items():
        found = sum(r[0] for r in rows)
        total = sum(r[1] for r in rows)
        ef = np.concatenate([r[2] for r in rows])
        ez = np.concatenate([r[3] for r in rows])
        dt = np.median([r[4] for r in rows])
        print(
            f"| {name} | {found}/{total} | {100 * np.median(ef):.3f} % | "
            f"{100 * np.median(ez):.2f} % | {100 * np.max(ez):.1f} % | "
            f"{dt:.1f} s ({dt / base:.2f}x) |"
        )
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
