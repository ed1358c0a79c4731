"""Option types of the ``calbench`` parser: every option is validated where it is parsed.

Each function converts one command-line string or raises
:class:`argparse.ArgumentTypeError`, which argparse turns into the one-line
error ``calbench: error: argument --rank-rtol: expected ..., got '-1'`` with
exit status 2, before any file is read or written. The bounds are those of
the README's "Command line" section.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from typing import NoReturn

from calib.io.plausibility import WEIGHT_RANGE

__all__ = [
    "ATTITUDE_WEIGHT_RANGE",
    "CMA_NOISE_RANGE_IN",
    "MAX_PARAMETER_NUMBER",
    "MAX_SEED",
    "MIN_SIGMA",
    "OneLineParser",
    "attitude_weight",
    "cases",
    "cma_noise_in",
    "file_name",
    "max_iter",
    "params_spec",
    "rank_rtol",
    "seed",
    "sigma",
    "sigma_list",
    "weight_item",
]

#: Largest seed: numpy's generators take any integer >= 0; the history store keeps 64-bit ones.
MAX_SEED = 2**63 - 1
#: Accepted nonzero --attitude-weight [length_unit^2/rad^2]: (sigma_pos/sigma_att)^2 for
#: a position noise within 1e-6 .. 1e6 length units per radian of attitude noise.
ATTITUDE_WEIGHT_RANGE = (1e-12, 1e12)
#: No parameter number reaches this (shape 1-42, theta0 43-48, k 49-54, sites from 55,
#: poly terms from 100); a range ends beyond it only by mistake.
MAX_PARAMETER_NUMBER = 100_000
#: Declared noise below this fraction of a length or angle unit is no instrument (and near
#: 1e-160 the whitened normal equations overflow and the covariance fails): 1e-12.
MIN_SIGMA = 1e-12
#: CMA noise per axis accepted by ``static --cma-noise-in`` [in].
CMA_NOISE_RANGE_IN = (1e-6, 1.0)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit status 2).

    argparse prints the usage block before the message; calbench's contract is
    one line ``calbench: error: ...`` naming the option (``--help`` shows the usage).
    """

    def error(self, message: str) -> NoReturn:
        """Print ``calbench: error: <message> (see '<prog> --help')`` and exit with 2."""
        msg = " ".join(message.split())
        self.exit(2, f"calbench: error: {msg} (see '{self.prog} --help')\n")

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        """As argparse's, through ``sys.exit`` (main() turns it into a return value)."""
        if message:
            sys.stderr.write(message)
        sys.exit(status)


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _finite(text: str) -> float:
    v = _float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def _int(text: str, what: str) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def rank_rtol(text: str) -> float:
    """``--rank-rtol``: a relative singular-value threshold, ``0 < R < 1``."""
    v = _float(text)
    if not 0.0 < v < 1.0:  # also refuses NaN
        raise argparse.ArgumentTypeError(f"expected a number > 0 and < 1, got {text!r}")
    return v


def max_iter(text: str) -> int:
    """``--max-iter``: an iteration cap, an integer >= 1."""
    v = _int(text, "an integer >= 1")
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def seed(text: str) -> int:
    """``--seed``: an integer ``0 .. 2**63 - 1``."""
    what = "an integer >= 0 (at most 2**63 - 1)"
    v = _int(text, what)
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def sigma(text: str) -> float:
    """``--sigma-position``, ``--sigma-attitude``: a declared noise, finite and > 0."""
    v = _finite(text)
    if not v >= MIN_SIGMA:
        raise argparse.ArgumentTypeError(
            f"expected a noise >= {MIN_SIGMA:g} (in the model file's unit), got {text!r}"
        )
    return v


def sigma_list(text: str) -> list[float]:
    """``--sigma-joints``: comma-separated holding noises, each finite and >= 0."""
    out = []
    for item in text.split(","):
        try:
            v = float(item)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected numbers separated by commas, got {text!r}"
            ) from None
        if not (math.isfinite(v) and (v == 0.0 or v >= MIN_SIGMA)):
            raise argparse.ArgumentTypeError(
                f"expected each value 0 or >= {MIN_SIGMA:g} and finite, got {item.strip()!r} "
                f"in {text!r}"
            )
        out.append(v)
    return out


def attitude_weight(text: str) -> float:
    """``--attitude-weight``: 0 or ``1e-12 .. 1e12`` [length_unit^2/rad^2]."""
    v = _finite(text)
    lo, hi = ATTITUDE_WEIGHT_RANGE
    if not (v == 0.0 or lo <= v <= hi):
        raise argparse.ArgumentTypeError(f"expected 0 or a weight {lo:g} .. {hi:g}, got {text!r}")
    return v


def weight_item(text: str) -> tuple[str, float]:
    """``--site-weight``/``--posture-weight`` ``NAME=W``: W is 0 or ``1e-6 .. 1e6``."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=WEIGHT, got {text!r}")
    try:
        w = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=WEIGHT, got {text!r}") from None
    lo, hi = WEIGHT_RANGE
    if not (math.isfinite(w) and (w == 0.0 or lo <= w <= hi)):
        raise argparse.ArgumentTypeError(
            f"expected a weight 0 or {lo:g} .. {hi:g}, got {value.strip()!r} in {text!r}"
        )
    return key.strip(), w


def cma_noise_in(text: str) -> float:
    """``static --cma-noise-in``: CMA repeatability per axis, ``1e-6 .. 1`` in."""
    v = _float(text)
    lo, hi = CMA_NOISE_RANGE_IN
    if not lo <= v <= hi:  # also refuses NaN and inf
        raise argparse.ArgumentTypeError(
            f"expected a CMA noise per axis of {lo:g} .. {hi:g} in, got {text!r}"
        )
    return v


_RANGE = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


def cases(text: str) -> tuple[int, ...]:
    """``static --cases``: Table 2.1 case numbers and ascending ranges, e.g. ``1-3,5``."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected case numbers 1-9 such as '1-9' or '1,5', got ''")
    out: list[int] = []
    for item in text.split(","):
        m = _RANGE.fullmatch(item)
        if m is None:
            raise argparse.ArgumentTypeError(
                f"expected case numbers and ranges such as '1-3,5', got {item.strip()!r}"
            )
        a, b = int(m.group(1)), int(m.group(2) or m.group(1))
        if b < a:
            raise argparse.ArgumentTypeError(f"range {item.strip()!r} runs backwards")
        if not (1 <= a and b <= 9):
            raise argparse.ArgumentTypeError(
                f"Table 2.1 has cases 1-9, got {item.strip()!r} in {text!r}"
            )
        out.extend(n for n in range(a, b + 1) if n not in out)
    return tuple(out)


def params_spec(text: str) -> str:
    """``--params``: a non-empty selection; ranges ascending and below 100000.

    Names and numbers are checked against the model later
    (:func:`calib.static.selection.parse_selection`); what can be refused
    without the model is refused here, at once.
    """
    if not text.strip():
        raise argparse.ArgumentTypeError(
            "expected parameter numbers, ranges or names such as '1-3,43-46' or 'a1,b1', got ''"
        )
    for item in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*-\s*(\d+)\s*", item)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if b < a:
                raise argparse.ArgumentTypeError(f"range {item.strip()!r} runs backwards")
            if b >= MAX_PARAMETER_NUMBER:
                raise argparse.ArgumentTypeError(
                    f"range {item.strip()!r} ends beyond any parameter number "
                    f"(they are below {MAX_PARAMETER_NUMBER})"
                )
    return text


def file_name(text: str) -> str:
    """An output or input path: a non-empty string."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a file or folder name, got ''")
    return text
