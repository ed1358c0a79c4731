"""Regenerate docs/residuals.md's diagnosis table and before/after figure.

Usage (from the repository root)::

    python tools/residual_diagnosis.py [--out docs/residuals]

Prints the Markdown table of :func:`bench.static.residual_diagnosis.diagnosis_table`
(paste it into docs/residuals.md; tests/test_residual_shape.py compares the two)
and writes ``before-after.png``: run I's case-5 residuals as the lab gives them,
the same data fitted with the axis tilts too, and the isotropic what-if.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.static.residual_diagnosis import diagnose, diagnosis_table, survey_line, truth_survey
from bench.static.residual_figure import plot_residual_comparison
from bench.static.residual_shape import AXIS_TILTS
from calib.static.identify import identify
from calib.static.selection import thesis_case

#: the truths of the survey: the default seed and the nine after it
SURVEY_SEEDS = range(20261212, 20261222)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/residuals", help="folder of before-after.png")
    args = ap.parse_args(argv)
    rows = diagnose()
    print(diagnosis_table(rows), end="")
    first, what_if = rows[0].fit, rows[-1].fit
    nominal = first.initial_model
    tilts = tuple(nominal.parameter(n).index for n in AXIS_TILTS)
    with_tilts = identify(nominal, first.problem.data, params=thesis_case(nominal, 5) + tilts)
    fits = {
        "case 5": first,
        "case 5 + axis tilts": with_tilts,
        "case 5, isotropic what-if": what_if,
    }
    path = plot_residual_comparison(fits, Path(args.out) / "before-after.png")
    print()
    for label, shapes in truth_survey(SURVEY_SEEDS).items():
        print(survey_line(label, shapes))
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
