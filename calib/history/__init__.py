"""History of calibration sessions per robot, in SQLite, with change detection.

Predictive maintenance (thesis section 3.3.3 and chapter 4): every session of
every robot in one embedded database file, its trends, and flags of parameters
that moved more than their uncertainty allows, at a stated false-alarm rate.

Modules by role:

- :mod:`calib.history.schema`: the on-disk schema, its version and migrations;
- :mod:`calib.history.encoding`: spectra at the precision of the measurement, deflated records;
- :mod:`calib.history.records`: the records stored and read, and the checks on input;
- :mod:`calib.history.raw`: references to raw data files by content (SHA-256);
- :mod:`calib.history.errors`: a locked or damaged store as one-line errors;
- :mod:`calib.history.store`: opening, recording, listing (one transaction per write);
- :mod:`calib.history.changes`: change detection (baseline, Birge ratio, Bonferroni);
- :mod:`calib.history.plot`: trend plots (matplotlib loaded on the first plot only).

The command line is ``calbench history record|list|plot|flag`` (:mod:`bench.cli.history`).
"""

from .changes import ChangeFlag, change_z, spectrum_threshold, static_threshold
from .errors import StoreDamagedError, StoreLockedError
from .plot import plot_trends
from .raw import RawFile
from .records import Estimate, ParameterSpectrum, RobotInfo, SessionInfo
from .schema import MIGRATIONS, SCHEMA_VERSION
from .store import HistoryStore, check_session, open_store

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "ChangeFlag",
    "Estimate",
    "HistoryStore",
    "ParameterSpectrum",
    "RawFile",
    "RobotInfo",
    "SessionInfo",
    "StoreDamagedError",
    "StoreLockedError",
    "change_z",
    "check_session",
    "open_store",
    "plot_trends",
    "spectrum_threshold",
    "static_threshold",
]
