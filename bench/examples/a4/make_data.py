"""Regenerate this folder: the seeded A4 example data set.

    python bench/examples/a4/make_data.py

What it writes and how it is made is documented in ``bench/examples/__init__.py``:
the nominal A4 model (thesis Table 2.2 initial estimates), a true model with
every parameter perturbed (seed 20260101), 36 calibration postures and 30
held-out postures measured with 0.001 in CMA noise and whole encoder counts.
The same seed gives byte-identical files (a test checks this folder).
"""

from pathlib import Path

from bench.examples import DEFAULT_SEED, make_a4_example

if __name__ == "__main__":
    make_a4_example(Path(__file__).parent, DEFAULT_SEED)
