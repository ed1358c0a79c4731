"""History of calibration sessions per robot, in SQLite, with change detection.

Predictive maintenance (thesis section 3.3.3 and chapter 4): every session of
every robot in one embedded database file, its trends, and flags of parameters
that moved more than their uncertainty allows, at a stated false-alarm rate.

Modules by role:

- :mod:`calib.history.schema`: the on-disk schema, its encodings, version and migrations;
- :mod:`calib.history.records`: the records stored and read, and the checks on input;
- :mod:`calib.history.store`: opening, recording, listing (one transaction per write);
- :mod:`calib.history.changes`: change detection (baseline, Birge ratio, Bonferroni);
- :mod:`calib.history.plot`: trend plots (matplotlib loaded on the first plot only).

The command line is ``calbench history record|list|plot|flag`` (:mod:`bench.cli.history`).
"""

from .changes import ChangeFlag, change_z, spectrum_threshold, static_threshold
from .plot import plot_trends
from .records import Estimate, ParameterSpectrum, RobotInfo, SessionInfo
from .schema import MIGRATIONS, SCHEMA_VERSION
from .store import HistoryStore, open_store

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "ChangeFlag",
    "Estimate",
    "HistoryStore",
    "ParameterSpectrum",
    "RobotInfo",
    "SessionInfo",
    "change_z",
    "open_store",
    "plot_trends",
    "spectrum_threshold",
    "static_threshold",
]
