"""The shipped A4 example: a seeded, documented virtual static calibration data set.

``make_a4_example(out_dir, seed=...)`` writes

- ``model.toml``: the nominal A4 (thesis Table 2.2 initial estimates);
- ``data.csv``: the 36 calibration postures (:func:`bench.robot.a4.a4_posture_plan`),
  three CRD balls each, encoder counts and CMA positions with 0.001 in noise;
- ``holdout.csv``: 30 further postures, uniform in joint space, same instruments;
- ``truth.toml``: the true parameter set in the model format;
- ``truth.json``: the seed, the perturbation sizes, the instrument settings,
  the true parameters by name, and the code version.

The same seed gives byte-identical files. ``examples/a4/`` in the repository
is this function's output for the default seed (``examples/a4/make_data.py``).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.static.synthetic import PerturbationSizes, measure_sites, perturb, readings_for_postures
from calib.io.files import write_json, write_measurements, write_model
from calib.static.results import code_version, parameter_values
from calib.units import INCH

__all__ = ["DEFAULT_SEED", "ExampleData", "a4_example", "make_a4_example"]

DEFAULT_SEED = 20260101
CMA_NOISE = 0.001 * INCH  # thesis 2.3.5.3: CMA repeatability +/- 0.001 in
N_HOLDOUT = 30


class ExampleData:
    """The example's models and data sets, in memory."""

    def __init__(self, seed: int, noise: float, sizes: PerturbationSizes):
        rng = np.random.default_rng(seed)
        self.seed = seed
        self.noise = noise
        self.sizes = sizes
        self.nominal = a4_nominal()
        self.truth = perturb(self.nominal, rng, sizes)
        V = readings_for_postures(self.truth, a4_posture_plan())
        self.data = measure_sites(self.truth, V, rng, noise=noise)
        Vh = readings_for_postures(self.truth, a4_random_postures(rng, N_HOLDOUT))
        labels = [f"h{i + 1}" for i in range(N_HOLDOUT)]
        self.holdout = measure_sites(self.truth, Vh, rng, noise=noise, labels=labels)
        self.holdout_exact = measure_sites(self.truth, Vh, rng, noise=0.0, labels=labels)


def a4_example(
    seed: int = DEFAULT_SEED, *, noise: float = CMA_NOISE, sizes: PerturbationSizes | None = None
) -> ExampleData:
    """Build the example in memory (see the module doc)."""
    return ExampleData(seed, noise, sizes or PerturbationSizes())


def truth_record(ex: ExampleData) -> dict:
    """``truth.json``: what generated the data."""
    t = ex.truth
    return {
        "format": "calbench-truth/1",
        "code_version": code_version(),
        "seed": ex.seed,
        "generator": "bench.examples.a4_example",
        "units": {"length": t.length_unit, "angle": t.angle_unit},
        "parameters": parameter_values(t),
        "instruments": {
            "cma_noise_per_axis": ex.noise / t.length_factor,
            "cma_noise_unit": t.length_unit,
            "encoder_counts_per_rev": 50000,
            "readings": "whole encoder counts (quill: 50,000 counts per inch)",
        },
        "perturbation_sizes_si": asdict(ex.sizes),
        "postures": {
            "calibration": "bench.robot.a4.a4_posture_plan (36)",
            "holdout": f"uniform in joint space ({N_HOLDOUT})",
        },
    }


def make_a4_example(out_dir: str | Path, seed: int = DEFAULT_SEED) -> ExampleData:
    """Write the example files into ``out_dir`` (created if needed)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex = a4_example(seed)
    write_model(ex.nominal, out / "model.toml")
    write_model(ex.truth, out / "truth.toml")
    write_measurements(ex.data, ex.nominal, out / "data.csv", float_format="%.8g")
    write_measurements(ex.holdout, ex.nominal, out / "holdout.csv", float_format="%.8g")
    write_json(truth_record(ex), out / "truth.json")
    return ex
