"""The shipped A4 example: a seeded, documented virtual static calibration data set.

``make_a4_example(out_dir, seed=...)`` writes

- ``model.toml``: the nominal A4 (thesis Table 2.2 initial estimates);
- ``data.csv``: the 36 calibration postures (:func:`bench.robot.a4.a4_posture_plan`),
  three CRD balls each, encoder counts and CMA positions with 0.001 in noise;
- ``holdout.csv``: 30 further postures, uniform in joint space, same instruments;
- ``truth.toml``: the true parameter set in the model format;
- ``truth.json``: the seed, the perturbation sizes, the instrument settings,
  the true parameters by name, and the code version.

The same seed gives byte-identical files. The folder :data:`A4_EXAMPLE_DIR`
(``bench/examples/a4/``, shipped as package data) is this function's output
for the default seed (``bench/examples/a4/make_data.py`` regenerates it);
``calbench example --out DIR`` writes the same files anywhere.
"""

from __future__ import annotations

from dataclasses import asdict
from importlib.resources import files
from pathlib import Path

import numpy as np

from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.static.synthetic import PerturbationSizes, measure_sites, perturb, readings_for_postures
from calib.io import write_json, write_measurements, write_model
from calib.static.results import parameter_values
from calib.units import INCH
from calib.version import code_version

__all__ = [
    "A4_EXAMPLE_DIR",
    "DEFAULT_SEED",
    "ROBOTS_DIR",
    "ExampleData",
    "a4_example",
    "make_a4_example",
    "truth_record",
]

#: The shipped example (package data): model.toml, data.csv, holdout.csv,
#: truth.toml, truth.json and make_data.py.
A4_EXAMPLE_DIR = Path(str(files(__name__).joinpath("a4")))
#: The shipped example arms (package data): ur5e.urdf (six axes) and panda.urdf
#: (seven axes), each written from its manufacturer's published DH table.
ROBOTS_DIR = Path(str(files(__name__).joinpath("robots")))
DEFAULT_SEED = 20260101
CMA_NOISE = 0.001 * INCH  # thesis 2.3.5.3: CMA repeatability +/- 0.001 in [m]
N_HOLDOUT = 30


class ExampleData:
    """The example's models and data sets, in memory.

    Parameters
    ----------
    seed : int
        Seed of the one random generator used for the truth and the noise.
    noise : float
        CMA noise per axis [m].
    sizes : PerturbationSizes
        Standard deviations of the parameter perturbations (SI).

    Attributes
    ----------
    nominal, truth : RobotModel
        The nominal A4 (what the calibration starts from) and the true robot.
    data, holdout : MeasurementSet
        36 calibration and 30 held-out postures, three sites each, noisy.
    holdout_exact : MeasurementSet
        The held-out postures without noise.
    """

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
    """Build the example in memory (see the module doc).

    Parameters
    ----------
    seed : int, optional
        Seed (default :data:`DEFAULT_SEED`, that of the shipped files).
    noise : float, optional
        CMA noise per axis [m] (default 0.001 in).
    sizes : PerturbationSizes, optional
        Perturbation sizes (default ``PerturbationSizes()``).

    Returns
    -------
    ExampleData
    """
    return ExampleData(seed, noise, sizes or PerturbationSizes())


def truth_record(ex: ExampleData) -> dict:
    """``truth.json``: what generated the data.

    Parameters
    ----------
    ex : ExampleData

    Returns
    -------
    dict
        ``format``, ``code_version``, ``seed``, ``generator``, ``units``,
        ``parameters`` (by name, in the model file's units), ``instruments``,
        ``perturbation_sizes_si`` and ``postures``.
    """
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
    """Write the example files into ``out_dir`` (created if needed).

    Parameters
    ----------
    out_dir : str or Path
        Folder for ``model.toml``, ``truth.toml``, ``data.csv``,
        ``holdout.csv`` and ``truth.json`` (written atomically).
    seed : int, optional
        Seed (default :data:`DEFAULT_SEED`).

    Returns
    -------
    ExampleData
        What was written, in memory.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex = a4_example(seed)
    write_model(ex.nominal, out / "model.toml")
    write_model(ex.truth, out / "truth.toml")
    write_measurements(ex.data, ex.nominal, out / "data.csv", float_format="%.8g")
    write_measurements(ex.holdout, ex.nominal, out / "holdout.csv", float_format="%.8g")
    write_json(truth_record(ex), out / "truth.json")
    return ex
