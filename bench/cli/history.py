"""``calbench history record|list|plot|flag``: the history store on the command line.

Exit status: 0 success (``flag``: no change flagged); 1 ``flag`` found changes
(one line each on stdout); 2 bad input (one line ``calbench: error: ...`` on
stderr). The store and its statistics are :mod:`calib.history`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from bench.cli.common import EXIT_OK
from calib.errors import CalibInputError

__all__ = ["EXIT_FLAGS", "add_history_parser", "cmd_history", "load_spectra"]

#: Exit status of ``calbench history flag`` when it flagged a change.
EXIT_FLAGS = 1


def add_history_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``history`` and its sub-commands to the ``calbench`` sub-parsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned for ``calbench``.
    """
    h = sub.add_parser(
        "history",
        help="the history store (SQLite): record, list, plot and flag sessions",
        description="History of calibration sessions per robot, in SQLite, with change "
        "detection. Exit status 0; 1 when 'flag' flags a change; 2 bad input.",
    )
    hs = h.add_subparsers(dest="history_command", required=True)
    r = hs.add_parser("record", help="store a session")
    r.add_argument("store")
    r.add_argument("model", help="calbench-model/1 TOML of the robot")
    r.add_argument("--taken-at", required=True, help="ISO-8601 with Z or an offset")
    r.add_argument("--result", help="RESULT.json (calbench-result/1)")
    r.add_argument("--spectra", help="npz: freq_hz, value:NAME (complex), std:NAME")
    r.add_argument("--settings", help="JSON file of instrument settings")
    r.add_argument("--label")
    for name, helptext in (("list", "list a robot's sessions"), ("flag", "flag changes")):
        p = hs.add_parser(name, help=helptext)
        p.add_argument("store")
        p.add_argument("robot")
    hs.choices["flag"].add_argument("--baseline", default="first", help="'first' or a count")
    hs.choices["flag"].add_argument("--alpha", type=float, default=0.01)
    p = hs.add_parser("plot", help="plot parameter trends (+/- 2 std)")
    p.add_argument("store")
    p.add_argument("robot")
    p.add_argument("names", nargs="+")
    p.add_argument("--out", required=True)


def load_spectra(path: str | Path) -> list[Any]:
    """The parameter spectra of an npz file (``calbench history record --spectra``).

    Parameters
    ----------
    path : str or Path
        npz with ``freq_hz`` (shape (n_freq,) [Hz]) and, per parameter ``NAME``,
        ``value:NAME`` (complex, shape (n_freq,)) and ``std:NAME`` (shape
        (n_freq,), same unit); no pickled objects.

    Returns
    -------
    list of calib.history.ParameterSpectrum
        In the file's order, without unit.

    Raises
    ------
    CalibInputError
        A file that is not such an npz (named in the message).
    """
    import numpy as np

    from calib.history import ParameterSpectrum

    try:
        with np.load(path, allow_pickle=False) as z:
            names = [k[6:] for k in z.files if k.startswith("value:")]
            missing = [k for k in ("freq_hz", *(f"std:{n}" for n in names)) if k not in z.files]
            if missing:
                raise CalibInputError(f"--spectra: no array {missing[0]!r}", path=str(path))
            f = z["freq_hz"]
            return [ParameterSpectrum(n, f, z["value:" + n], z["std:" + n]) for n in names]
    except CalibInputError:
        raise
    except ValueError as e:
        raise CalibInputError(f"--spectra: not a spectra npz ({e})", path=str(path)) from None


def _json_file(path: str, option: str) -> Any:
    try:
        return json.loads(Path(path).read_text("utf-8"))
    except ValueError as e:
        raise CalibInputError(f"{option}: not JSON ({e})", path=path) from None


def cmd_history(args: argparse.Namespace) -> int:
    """Run ``calbench history record|list|plot|flag``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by the parser of :func:`add_history_parser`.

    Returns
    -------
    int
        0; 1 when ``flag`` flagged a change.

    Raises
    ------
    CalibInputError, OSError
        Bad input (``calbench`` prints one line and exits with 2).
    """
    from calib.history import open_store, plot_trends
    from calib.history.schema import utc_text
    from calib.io import read_model

    cmd = args.history_command
    if not Path(args.store).exists() and cmd != "record":
        raise CalibInputError("no such store", path=args.store)
    try:
        with open_store(args.store) as store:
            if cmd == "record":
                sid = store.record_session(
                    read_model(args.model),
                    taken_at=args.taken_at,
                    result_record=_json_file(args.result, "--result") if args.result else None,
                    spectra=load_spectra(args.spectra) if args.spectra else None,
                    settings=_json_file(args.settings, "--settings") if args.settings else None,
                    label=args.label,
                )
                print(f"session {sid}")
            elif cmd == "list":
                for s in store.sessions(args.robot):
                    kinds = ("static " if s.has_static else "") + " ".join(s.spectra)
                    print(f"{s.id}\t{utc_text(s.taken_at)}\t{s.label or ''}\t{kinds.strip()}")
            elif cmd == "plot":
                plot_trends(store, args.robot, args.names, args.out)
            else:
                base = args.baseline if args.baseline == "first" else _count(args.baseline)
                flags = store.flag_changes(args.robot, baseline=base, alpha=args.alpha)
                for f in flags:
                    print(f.describe())
                return EXIT_FLAGS if flags else EXIT_OK
    except CalibInputError:
        raise
    except ValueError as e:  # anything else the input made numpy or the store refuse
        raise CalibInputError(str(e)) from None
    return EXIT_OK


def _count(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise CalibInputError(f"--baseline: expected 'first' or a count, got {text!r}") from None
