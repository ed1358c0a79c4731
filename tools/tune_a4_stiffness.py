"""Offline tuner: the compliant A4's joint stiffnesses that give thesis Table 3.1's modes.

Not part of the product: the vibration lab uses the committed output, the
tuple ``A4_VIBRATION_COMPLIANCE`` in ``bench/dynamics/spec.py``. This script
recomputes it from the design table ``A4_VIBRATION_DESIGN`` of
``tools/a4_stiffness_design.py`` (the mathematics: ``tools/a4_stiffness_tuning.py``).

Usage (from the repository root, with the project's venv)::

    python tools/tune_a4_stiffness.py            # tune, print the constants and the report
    python tools/tune_a4_stiffness.py --check    # do the committed constants meet the objective?
    python tools/tune_a4_stiffness.py --write    # tune, rewrite the tuple in bench/dynamics/spec.py

How to update the constants: change the design table (or the targets and
settings of ``tune_to_table_3_1``, or ``bench/robot/models/a4.xml``'s masses),
run with ``--write``, review the diff of ``bench/dynamics/spec.py``, then run
``tests/test_tune_a4_stiffness.py`` and ``tests/test_dynamics.py`` (the modal tests pin
the resulting frequencies, dominances and sag). The exit status is 0 only when every target
is met.

The method
----------
Masses are those of ``a4.xml``; twelve of the sixteen compliant joints have
their stiffness tuned (least squares on log-stiffness) so that, at
:func:`bench.dynamics.modal_posture` with the servos on, the first twelve natural
frequencies are Table 3.1's (9 ... 88 Hz; within 4 %), the two highest are
dominated by the quill's lateral and longitudinal bending (thesis 3.3.4.3:
"the 71 Hertz mode ... lateral (with respect to the lower arm) first-mode
vibration of the vertical link, and the 90 Hertz mode ... longitudinal"),
the next mode is above 100 Hz (it is a motor mode, 150 Hz) and the gravity
sag of the CRD balls stays below 1 mm. The other four joints are stiff
(modes at 220-420 Hz) but remain coordinates. Each mode's damping is the
strain-weighted mean of its joints' design ratios (1-3 %), servo damping
included. The committed tuple is the output with the defaults (4 digits).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from a4_stiffness_design import A4_VIBRATION_DESIGN, JointDesign
from a4_stiffness_tuning import (
    TuningProblem,
    TuningResult,
    modal_strain_damping,
    residual_function,
    round_significant,
    tune_to_table_3_1,
    tuning_problem,
)

from bench.robot.compliance import A4_COMPLIANCE, CompliantJoint
from calib.io import atomic_write_text

__all__ = [
    "A4_VIBRATION_DESIGN",
    "SPEC_PATH",
    "JointDesign",
    "TuningProblem",
    "TuningResult",
    "check_committed",
    "format_constants",
    "main",
    "modal_strain_damping",
    "replace_constants",
    "tune_to_table_3_1",
    "tuning_problem",
]

#: The file holding the committed constants.
SPEC_PATH = Path(__file__).resolve().parents[1] / "bench" / "robot" / "compliance.py"
_BLOCK = re.compile(
    r"^A4_COMPLIANCE: tuple\[CompliantJoint, \.\.\.\] = \(\n.*?^\)\n",
    re.MULTILINE | re.DOTALL,
)


# -- the committed constants ----------------------------------------------------------------------


def format_constants(compliance: Sequence[CompliantJoint]) -> str:
    """The Python source of the committed tuple, as it stands in ``bench/dynamics/spec.py``.

    Parameters
    ----------
    compliance : sequence of CompliantJoint
        Usually :attr:`TuningResult.compliance`.

    Returns
    -------
    str
        ``A4_VIBRATION_COMPLIANCE: tuple[CompliantJoint, ...] = (`` ... ``)``,
        one joint a line, ending with a newline.
    """
    lines = ["A4_COMPLIANCE: tuple[CompliantJoint, ...] = ("]
    for c in compliance:
        lines.append(
            f'    CompliantJoint({c.slot}, "{c.kind}", "{c.axis}", '
            f"{float(c.stiffness)!r}, {float(c.damping)!r}),"
        )
    return "\n".join([*lines, ")"]) + "\n"


def replace_constants(source: str, compliance: Sequence[CompliantJoint]) -> str:
    """``source`` (the text of ``spec.py``) with the committed tuple replaced.

    Parameters
    ----------
    source : str
        Text of ``bench/dynamics/spec.py``.
    compliance : sequence of CompliantJoint
        The new constants.

    Returns
    -------
    str
        The same text with exactly the tuple's block replaced.
    """
    new, n = _BLOCK.subn(lambda _: format_constants(compliance), source)
    if n != 1:
        raise ValueError(f"expected one A4_COMPLIANCE block, found {n}")
    return new


def check_committed(
    *,
    tolerance: float = 0.05,
    max_sag: float = 1.0e-3,
    min_next_hz: float = 100.0,
    min_dominance: float = 0.6,
) -> dict[str, bool]:
    """Whether the committed :data:`~bench.dynamics.A4_VIBRATION_COMPLIANCE` meets the objective.

    Without running the optimizer: the committed stiffnesses must meet every
    target of :func:`tune_to_table_3_1` (with its success margins), be a
    stationary point of its cost (one more least-squares run from them
    lowers the cost by less than the 4-digit rounding can), and their
    dampers must be what :func:`modal_strain_damping` derives from them.

    Parameters
    ----------
    tolerance, max_sag, min_next_hz, min_dominance
        As in :func:`tune_to_table_3_1` (the defaults are its defaults).

    Returns
    -------
    dict of str to bool
        One entry per check.
    """
    from scipy.optimize import least_squares

    problem = tuning_problem()
    committed = A4_COMPLIANCE
    nt = len(problem.target_hz)
    x = problem.x_of(committed)
    f, strain, sag, _ = problem.analyse(x)
    dominance = np.array([strain[problem.lat, nt - 2], strain[problem.lon, nt - 1]])
    residual = residual_function(problem, max_sag, min_next_hz, min_dominance)
    cost = 0.5 * float(np.sum(residual(x) ** 2))
    refined = least_squares(residual, x, method="trf", max_nfev=50)
    k_comp = np.array([c.stiffness for c in committed])
    c_comp = [round_significant(c) for c in modal_strain_damping(problem, k_comp)]
    pairs = zip(committed, problem.design, strict=True)
    fixed_ok = all(c.stiffness == j.stiffness for c, j in pairs if not j.tuned)
    return {
        f"frequencies within {100 * tolerance:g} %": bool(
            np.max(np.abs(f[:nt] / problem.target_hz - 1)) <= tolerance
        ),
        "quill dominance": bool(np.all(dominance >= min_dominance - 0.02)),
        f"next mode above {min_next_hz:g} Hz": bool(f[nt] >= 0.98 * min_next_hz),
        f"sag below {1e3 * max_sag:g} mm": bool(sag <= 1.05 * max_sag),
        "fixed joints at their design stiffness": fixed_ok,
        "a stationary point of the cost": bool(refined.cost > cost - 1e-3 * max(cost, 1.0)),
        "dampers from the modal strain energy": c_comp == [c.damping for c in committed],
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: tune and print (default), ``--check`` or ``--write``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 when every target (or check) is met, else 1.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--check", action="store_true", help="check the committed constants without tuning"
    )
    group.add_argument(
        "--write", action="store_true", help=f"rewrite the committed tuple in {SPEC_PATH.name}"
    )
    parser.add_argument("--starts", type=int, default=12, help="least-squares starts (default 12)")
    args = parser.parse_args(argv)
    if args.check:
        checks = check_committed()
        for name, ok in checks.items():
            print(f"{'ok  ' if ok else 'FAIL'} {name}")
        return 0 if all(checks.values()) else 1
    result = tune_to_table_3_1(n_starts=args.starts)
    print(format_constants(result.compliance), end="")
    print(
        f"# {result.message}; {result.nfev} evaluations in {result.seconds:.2f} s\n"
        "# frequencies [Hz]: "
        + " ".join(f"{x:.2f}" for x in result.freq_hz[: len(result.target_hz) + 1])
        + "\n"
        f"# quill dominance {np.round(result.dominance, 3)}, sag {1e3 * result.sag:.3f} mm"
    )
    if args.write:
        text = SPEC_PATH.read_text(encoding="utf-8")
        new = replace_constants(text, result.compliance)
        if new != text:
            atomic_write_text(SPEC_PATH, new)
            print(f"# wrote {SPEC_PATH}")
        else:
            print(f"# {SPEC_PATH} already holds these constants")
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
