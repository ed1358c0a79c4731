"""Selecting the parameters to estimate: by number, name, range or thesis case.

A specification is a comma-separated list of items; each item is a thesis
number (``8``), a range of numbers (``1-3``), a name (``b2``, ``theta01``,
``ball1.x``) or a range of names of one kind (``a1-c1`` is not allowed:
ranges are numeric only). ``case:N`` (or :func:`thesis_case`) gives the nine
cases of Table 2.1 for the GE A4.
"""

from __future__ import annotations

import re

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

__all__ = ["THESIS_CASES", "parse_selection", "preference_order", "thesis_case"]


def _nums(spec: str) -> tuple[int, ...]:
    out: list[int] = []
    for item in spec.split(","):
        a, _, b = item.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return tuple(out)


#: Table 2.1, "Optimized Parameter Cases", by thesis parameter number.
THESIS_CASES: dict[int, tuple[int, ...]] = {
    1: _nums("1-3,7-9,13-15,19-21,25-27,43-46,49-52"),
    2: _nums("1-3,7-9,13-15,19-21,25-27,43-46"),
    3: _nums("1-3,7-9,13-15,19-21,25-30,43-46"),
    4: _nums("1-3,7-9,13-21,25-30,43-46"),
    5: _nums("1-3,7-9,13-30,43-46"),
    6: _nums("5-6,11-12,17-18,23-24,29-30,43-46"),
    7: _nums("5-6,11-12,17-18,23-27,29-30,43-46"),
    8: _nums("4-6,43-46"),
    9: _nums("4-6,10-12,43-46"),
}


def thesis_case(model: RobotModel, case: int) -> tuple[int, ...]:
    """Parameter indices of a Table 2.1 case (defined for a four-joint chain).

    Parameters
    ----------
    model : RobotModel
        A four-joint model (the GE A4's structure).
    case : int
        Case 1 to 9 of Table 2.1.

    Returns
    -------
    tuple of int
        Indices into ``model.parameters``, sorted.
    """
    if case not in THESIS_CASES:
        raise CalibInputError(f"case {case}: Table 2.1 defines cases 1 to 9")
    if model.n_joints != 4:
        raise CalibInputError(
            f"case {case}: the Table 2.1 cases are defined for the four-joint GE A4, "
            f"this model has {model.n_joints} joints"
        )
    return tuple(model.parameter(n).index for n in THESIS_CASES[case])


_RANGE = re.compile(r"^\s*(\d+)\s*-\s*(\d+)\s*$")


def parse_selection(model: RobotModel, spec: str) -> tuple[int, ...]:
    """Parameter indices (sorted, unique) named by a selection specification.

    Parameters
    ----------
    model : RobotModel
        Supplies names and thesis numbers.
    spec : str
        Items separated by commas (module docstring), or ``case:N``.

    Returns
    -------
    tuple of int
        Indices into ``model.parameters``.

    Raises
    ------
    CalibInputError
        For an unknown name or number, an empty or reversed range.
    """
    spec = spec.strip()
    if spec.lower().startswith("case:"):
        try:
            return thesis_case(model, int(spec[5:]))
        except ValueError as e:
            if isinstance(e, CalibInputError):
                raise
            raise CalibInputError(f"--params {spec!r}: expected case:N with N in 1..9") from None
    by_number = {p.number: p.index for p in model.parameters}
    by_name = {p.name: p.index for p in model.parameters}
    chosen: set[int] = set()
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            raise CalibInputError(f"--params {spec!r}: empty item")
        m = _RANGE.match(item)
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            if hi < lo:
                raise CalibInputError(f"--params: range {item!r} runs backwards")
            numbers = [n for n in range(lo, hi + 1) if n in by_number]
            if not numbers:
                raise CalibInputError(f"--params: range {item!r} names no parameter of this model")
            chosen.update(by_number[n] for n in numbers)
        elif item.isdigit():
            if int(item) not in by_number:
                raise CalibInputError(
                    f"--params: parameter number {item} does not exist in this model "
                    f"({_number_ranges(model)})"
                )
            chosen.add(by_number[int(item)])
        elif item in by_name:
            chosen.add(by_name[item])
        else:
            raise CalibInputError(
                f"--params: unknown parameter name {item!r} (names look like a1, alpha2, "
                f"theta01, k3{', ' + model.sites[0].name + '.x' if model.sites else ''})"
            )
    return tuple(sorted(chosen))


def _number_ranges(model: RobotModel) -> str:
    parts = []
    label = {"shape": "shape", "theta0": "theta0", "k": "k", "site": "sites"}
    for kind in ("shape", "theta0", "k", "site", "poly"):
        nums = sorted(p.number for p in model.parameters if p.kind == kind)
        runs: list[list[int]] = []
        for x in nums:  # contiguous runs (n > 6 continues from 1000 on)
            if runs and x == runs[-1][1] + 1:
                runs[-1][1] = x
            else:
                runs.append([x, x])
        if kind == "poly" and nums:
            runs = [[nums[0], nums[-1]]]
        if runs:
            text = ", ".join(f"{a}-{b}" if b > a else str(a) for a, b in runs)
            parts.append(f"{label.get(kind, 'polynomial terms')} {text}")
    return ", ".join(parts)


def preference_order(model: RobotModel) -> list[int]:
    """Tie-break ranks for the automatic base set (lower is kept first).

    Between parameters the data cannot separate, keep: the robot's place in
    the measuring frame (``a1 b1 c1``: a moved CMA zero then shows there, as
    in the thesis' run II), then joint zero offsets and slopes (a controller
    takes them directly, and ``alpha_i`` trades with ``theta0_i`` on every
    revolute axis), then the other lengths, then angles, each by thesis
    number, then site coordinates, then compliance terms (a compliance that
    the data cannot tell from geometry, under a constant load say, is fixed
    and the geometry kept: docs/compliance.md).

    Parameters
    ----------
    model : RobotModel
        The model whose parameters are ranked.

    Returns
    -------
    list of int
        Rank of each parameter, in the order of ``model.parameters``.
    """

    def key(p):
        if p.kind == "shape":
            group = 0 if (p.slot == 1 and p.component < 3) else (4 if p.component < 3 else 5)
        else:
            group = {"theta0": 1, "k": 2, "poly": 3, "site": 6, "compliance": 7}[p.kind]
        return (group, p.number)

    ranked = sorted(model.parameters, key=key)
    rank = [0] * len(ranked)
    for r, p in enumerate(ranked):
        rank[p.index] = r
    return rank
