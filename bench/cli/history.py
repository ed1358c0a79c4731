"""``calbench history record|list|plot|flag``: the history store on the command line.

Exit status: 0 success (``flag``: no change flagged); 1 ``flag`` found changes
(one line each on stdout); 2 bad input (one line ``calbench: error: ...`` on
stderr), including a store that is a directory, damaged, not a store, or locked
by another process for longer than ``--wait`` seconds (default 60).

``record`` reads and checks every input before it opens the store, so bad input
never creates one, and checks the store's pages (``PRAGMA quick_check``) before
it writes, so nothing is added to a damaged store; ``list``, ``plot`` and
``flag`` never create or initialize a store (a missing or empty file is an
error, left as it was). The store and its statistics are :mod:`calib.history`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from bench.cli.common import EXIT_OK
from calib.errors import CalibInputError

__all__ = ["DEFAULT_WAIT_S", "EXIT_FLAGS", "add_history_parser", "cmd_history", "load_spectra"]

#: Exit status of ``calbench history flag`` when it flagged a change.
EXIT_FLAGS = 1
#: Default of ``--wait``: how long [s] a command waits for another process's lock.
DEFAULT_WAIT_S = 60.0


def _seconds(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not 0 <= x < float("inf"):
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {text!r}")
    return x


def _add_store(p: argparse.ArgumentParser) -> None:
    p.add_argument("store", help="the history store (SQLite file)")
    p.add_argument(
        "--wait",
        type=_seconds,
        default=DEFAULT_WAIT_S,
        metavar="SECONDS",
        help="how long to wait while another process holds the store's lock, then fail "
        f"with exit status 2 (default {DEFAULT_WAIT_S:g})",
    )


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
    _add_store(r)
    r.add_argument("model", help="calbench-model/1 TOML of the robot")
    r.add_argument("--taken-at", required=True, help="ISO-8601 with Z or an offset")
    r.add_argument("--result", help="RESULT.json (calbench-result/1)")
    r.add_argument("--spectra", help="npz: freq_hz, value:NAME (complex), std:NAME")
    r.add_argument("--settings", help="JSON file of instrument settings")
    r.add_argument("--label")
    r.add_argument(
        "--raw-file",
        action="append",
        default=[],
        metavar="PATH",
        help="a raw data file of the session, referenced by SHA-256 (not copied); repeatable",
    )
    for name, helptext in (("list", "list a robot's sessions"), ("flag", "flag changes")):
        p = hs.add_parser(name, help=helptext)
        _add_store(p)
        p.add_argument("robot")
    hs.choices["flag"].add_argument("--baseline", default="first", help="'first' or a count")
    hs.choices["flag"].add_argument("--alpha", type=float, default=0.01)
    p = hs.add_parser("plot", help="plot parameter trends (+/- 2 std)")
    _add_store(p)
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

    try:
        if args.history_command == "record":
            return _record(args)
        with open_store(args.store, timeout_s=args.wait, create=False) as store:
            return _read(store, args, plot_trends)
    except CalibInputError:
        raise
    except ValueError as e:  # anything else the input made numpy or the store refuse
        raise CalibInputError(str(e)) from None


def _record(args: argparse.Namespace) -> int:
    """Read and check every input, then open (or create) the store and record."""
    from calib.history import RawFile, StoreDamagedError, check_session, open_store
    from calib.io import read_model

    session: dict[str, Any] = {
        "taken_at": args.taken_at,
        "result_record": _json_file(args.result, "--result") if args.result else None,
        "spectra": load_spectra(args.spectra) if args.spectra else None,
        "settings": _json_file(args.settings, "--settings") if args.settings else None,
        "label": args.label,
        "raw_files": [RawFile.of(p) for p in args.raw_file],
    }
    model = read_model(args.model)
    check_session(model, **session)
    with open_store(args.store, timeout_s=args.wait) as store:
        problems = store.integrity_check(quick=True)  # never add to a damaged store
        if problems != "ok":
            first = problems.splitlines()[0]
            raise StoreDamagedError(
                f"store is damaged ({first}); nothing recorded; restore it from a backup",
                path=args.store,
            )
        sid = store.record_session(model, **session)
    print(f"session {sid}")
    return EXIT_OK


def _read(store: Any, args: argparse.Namespace, plot_trends: Any) -> int:
    from calib.history.schema import utc_text

    cmd = args.history_command
    if cmd == "list":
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
    return EXIT_OK


def _count(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise CalibInputError(f"--baseline: expected 'first' or a count, got {text!r}") from None
