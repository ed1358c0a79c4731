"""The study file (TOML, ``calbench-study/1``) and its typed form :class:`StudySpec`.

A study is a grid or a random sample over *factors* with a number of
replicates. Every task setting has a default; ``[fixed]`` overrides it for
all tasks and ``[factors]`` gives the levels a setting takes::

    format = "calbench-study/1"
    name = "plans"
    kind = "static"            # "static" (calibration) or "wear" (predictive maintenance)
    seed = 20261217
    replicates = 10
    design = "grid"            # or "random", with samples = N combinations

    [fixed]
    lab = "mujoco"

    [factors]
    plan = ["thesis", "uniform", "optimal"]
    n_postures = [12, 24, 36]
    noise_um = { low = 5.0, high = 50.0, log = true }   # random designs only

The settings of each kind, their defaults and meaning are in :mod:`bench.study.settings`
(:data:`STATIC_SETTINGS` and :data:`WEAR_SETTINGS`, re-exported here); a robot other than the
built-in ``a4`` is declared in ``[robots.NAME]`` (:mod:`bench.study.robots`).
Bad input raises :class:`calib.errors.CalibInputError` naming the file and
the key.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.study.settings import KINDS, STATIC_SETTINGS, WEAR_SETTINGS, Setting
from calib.errors import CalibInputError

__all__ = [
    "FORMAT",
    "STATIC_SETTINGS",
    "WEAR_SETTINGS",
    "Factor",
    "RobotFile",
    "Setting",
    "StudySpec",
    "parse_spec",
    "read_spec",
]

FORMAT = "calbench-study/1"


@dataclass(frozen=True)
class Factor:
    """A setting that varies over the study.

    Attributes
    ----------
    name : str
    levels : tuple
        The values (grid designs; random designs draw one uniformly).
    low, high : float, optional
        A continuous range instead of levels (random designs, float settings).
    log : bool
        Draw the range uniformly in log scale.
    """

    name: str
    levels: tuple = ()
    low: float | None = None
    high: float | None = None
    log: bool = False

    def record(self) -> dict[str, Any]:
        """Plain form for the spec's hash and ``study.json``."""
        if self.levels:
            return {"name": self.name, "levels": list(self.levels)}
        return {"name": self.name, "low": self.low, "high": self.high, "log": self.log}


@dataclass(frozen=True)
class RobotFile:
    """A robot declared in ``[robots.NAME]``: a model TOML and its joint travel.

    Attributes
    ----------
    name : str
    model : Path
        ``calbench-model/1`` file (relative paths: from the study file's folder).
    limits : tuple of (float, float)
        Lower and upper travel per joint, in the model file's units.
    plan : Path, optional
        Reference ("thesis") plan: a measurement CSV whose postures' readings are used.
    """

    name: str
    model: Path
    limits: tuple[tuple[float, float], ...]
    plan: Path | None = None

    def record(self) -> dict[str, Any]:
        """Plain form for the spec's hash."""
        return {
            "name": self.name,
            "model": str(self.model),
            "limits": [list(x) for x in self.limits],
            "plan": None if self.plan is None else str(self.plan),
        }


@dataclass(frozen=True)
class StudySpec:
    """A parsed study.

    Attributes
    ----------
    name, kind : str
    seed : int
        Study seed; every task's seeds derive from it and the task's coordinates.
    replicates : int
    design : {"grid", "random"}
    samples : int
        Factor combinations drawn by a random design (0 for a grid).
    fixed : dict
        Every setting of the kind with its value for all tasks (defaults
        filled in; a factor's entry is its default).
    factors : tuple of Factor
    robots : dict of str to RobotFile
    source : str
        The file it came from (for messages).
    """

    name: str
    kind: str
    seed: int
    replicates: int
    design: str
    samples: int
    fixed: dict[str, Any]
    factors: tuple[Factor, ...]
    robots: dict[str, RobotFile] = field(default_factory=dict)
    source: str = "<memory>"

    def record(self) -> dict[str, Any]:
        """Plain, canonical form (what the hash covers)."""
        return {
            "format": FORMAT,
            "name": self.name,
            "kind": self.kind,
            "seed": self.seed,
            "replicates": self.replicates,
            "design": self.design,
            "samples": self.samples,
            "fixed": {k: list(v) if isinstance(v, tuple) else v for k, v in self.fixed.items()},
            "factors": [f.record() for f in self.factors],
            "robots": {k: r.record() for k, r in sorted(self.robots.items())},
        }

    @property
    def digest(self) -> str:
        """SHA-256 of the canonical record: a resumed study must have the same."""
        text = json.dumps(self.record(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def factor_names(self) -> tuple[str, ...]:
        """Names of the varying settings, in file order."""
        return tuple(f.name for f in self.factors)


def _robots(raw: Any, src: str, folder: Path) -> dict[str, RobotFile]:
    if not isinstance(raw, dict):
        raise CalibInputError(f"{src}: robots: expected tables [robots.NAME]")
    out = {}
    for name, tab in raw.items():
        where = f"{src}: robots.{name}"
        if name == "a4":
            raise CalibInputError(f"{where}: 'a4' is built in; choose another name")
        if not isinstance(tab, dict) or "model" not in tab or "limits" not in tab:
            raise CalibInputError(
                f"{where}: expected keys model = 'file.toml', limits = [[lo, hi], ...]"
            )
        unknown = set(tab) - {"model", "limits", "plan"}
        if unknown:
            raise CalibInputError(f"{where}: unknown key {sorted(unknown)[0]!r}")
        lim = tab["limits"]
        ok = (
            isinstance(lim, list)
            and lim
            and all(
                isinstance(x, list)
                and len(x) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in x)
                and x[0] < x[1]
                for x in lim
            )
        )
        if not ok:
            raise CalibInputError(
                f"{where}.limits: expected [[lower, upper], ...] with lower < upper per joint, "
                f"got {lim!r}"
            )
        plan = tab.get("plan")
        if plan is not None and not isinstance(plan, str):
            raise CalibInputError(f"{where}.plan: expected a file name, got {plan!r}")
        out[name] = RobotFile(
            name,
            folder / tab["model"],
            tuple((float(a), float(b)) for a, b in lim),
            None if plan is None else folder / plan,
        )
    return out


def _factor(name: str, raw: Any, setting: Setting, design: str, where: str) -> Factor:
    if isinstance(raw, dict):
        if design != "random":
            raise CalibInputError(f"{where}: a range {{low, high}} needs design = 'random'")
        if setting.kind != "float":
            raise CalibInputError(
                f"{where}: a range needs a number setting ({name} is {setting.kind})"
            )
        unknown = set(raw) - {"low", "high", "log"}
        if unknown or "low" not in raw or "high" not in raw:
            raise CalibInputError(f"{where}: expected {{ low = X, high = Y, log = false }}")
        lo = setting.coerce(raw["low"], f"{where}.low")
        hi = setting.coerce(raw["high"], f"{where}.high")
        log = raw.get("log", False)
        if not isinstance(log, bool):
            raise CalibInputError(f"{where}.log: expected true or false, got {log!r}")
        if not lo < hi:
            raise CalibInputError(f"{where}: expected low < high, got {lo!r} and {hi!r}")
        return Factor(name, low=lo, high=hi, log=log)
    if not isinstance(raw, list) or not raw:
        raise CalibInputError(f"{where}: expected a non-empty list of levels, got {raw!r}")
    levels = tuple(setting.coerce(v, f"{where}[{i}]") for i, v in enumerate(raw))
    if len(set(levels)) != len(levels):
        raise CalibInputError(f"{where}: levels repeat, got {raw!r}")
    return Factor(name, levels=levels)


def parse_spec(
    raw: dict[str, Any], source: str = "<memory>", folder: Path | None = None
) -> StudySpec:
    """A :class:`StudySpec` from the parsed TOML tables.

    Parameters
    ----------
    raw : dict
        The file's content (``tomllib.loads``).
    source : str
        File name for messages.
    folder : Path, optional
        Where relative robot files are (default: the current folder).

    Returns
    -------
    StudySpec
    """
    src = source
    allowed = {
        "format",
        "name",
        "kind",
        "seed",
        "replicates",
        "design",
        "samples",
        "fixed",
        "factors",
        "robots",
    }
    for key in raw:
        if key not in allowed:
            raise CalibInputError(
                f"{src}: unknown key {key!r} (expected {', '.join(sorted(allowed))})"
            )
    if raw.get("format") != FORMAT:
        raise CalibInputError(f"{src}: format: expected {FORMAT!r}, got {raw.get('format')!r}")
    name = raw.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise CalibInputError(f"{src}: name: expected a string, got {name!r}")
    kind = raw.get("kind", "static")
    if kind not in KINDS:
        raise CalibInputError(f"{src}: kind: expected 'static' or 'wear', got {kind!r}")
    settings = KINDS[kind]
    seed = raw.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CalibInputError(f"{src}: seed: expected a whole number >= 0, got {seed!r}")
    reps = raw.get("replicates", 1)
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise CalibInputError(f"{src}: replicates: expected a whole number >= 1, got {reps!r}")
    design = raw.get("design", "grid")
    if design not in ("grid", "random"):
        raise CalibInputError(f"{src}: design: expected 'grid' or 'random', got {design!r}")
    samples = raw.get("samples", 0)
    if design == "random":
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise CalibInputError(
                f"{src}: samples: a random design needs samples >= 1, got {samples!r}"
            )
    elif "samples" in raw:
        raise CalibInputError(f"{src}: samples: only for design = 'random'")
    fixed = {k: s.default for k, s in settings.items()}
    tables = {}
    for tab in ("fixed", "factors"):
        t = raw.get(tab, {})
        if not isinstance(t, dict):
            raise CalibInputError(f"{src}: {tab}: expected a table [{tab}]")
        for key in t:
            if key not in settings:
                raise CalibInputError(
                    f"{src}: {tab}.{key}: unknown {kind} setting (expected one of "
                    f"{', '.join(settings)})"
                )
        tables[tab] = t
    for key, v in tables["fixed"].items():
        if key in tables["factors"]:
            raise CalibInputError(f"{src}: {key}: both in [fixed] and in [factors]")
        fixed[key] = settings[key].coerce(v, f"{src}: fixed.{key}")
    factors = tuple(
        _factor(k, v, settings[k], design, f"{src}: factors.{k}")
        for k, v in tables["factors"].items()
    )
    robots = _robots(raw.get("robots", {}), src, folder or Path("."))
    if kind == "static":
        known = {"a4", *robots}
        levels = next((f.levels for f in factors if f.name == "robot"), (fixed["robot"],))
        for r in levels:
            if r not in known:
                raise CalibInputError(
                    f"{src}: robot {r!r}: expected 'a4' or a robot declared in [robots.NAME]"
                )
    elif not fixed["baseline"] <= fixed["onset"] < fixed["months"]:
        raise CalibInputError(
            f"{src}: wear: expected baseline <= onset < months, got {fixed['baseline']}, "
            f"{fixed['onset']}, {fixed['months']}"
        )
    return StudySpec(name, kind, seed, reps, design, samples, fixed, factors, robots, source)


def read_spec(path: str | Path) -> StudySpec:
    """Read and check a study file.

    Parameters
    ----------
    path : str or Path
        ``calbench-study/1`` TOML file.

    Returns
    -------
    StudySpec

    Raises
    ------
    CalibInputError
        A one-line message naming the file and the key (or the TOML line).
    """
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise CalibInputError(f"{p}: {e}") from None
    except UnicodeDecodeError:
        raise CalibInputError(f"{p}: not a UTF-8 text file") from None
    return parse_spec(raw, str(p), p.parent)
