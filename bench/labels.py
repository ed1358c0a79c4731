"""Labels of quantities that people read in several outputs: one meaning per label.

Each label names one quantity wherever it is printed (command line, ``summary.md``,
``report.html``, the README); docs/report.md, "Labels", says which is which.
"""

from __future__ import annotations

__all__ = ["HELDOUT_EXACT", "HELDOUT_READINGS"]

#: RMS position error of a model over held-out postures against their exact
#: (noise-free) positions: only a virtual lab knows it (summary.json's
#: ``holdout_rms_before_in`` / ``holdout_rms_after_in``, ``calbench lab``)
HELDOUT_EXACT = "held-out error vs exact"
#: RMS position error against the measured held-out positions, their noise
#: included: what ``calbench calibrate --holdout`` prints and result.json's
#: ``holdout`` records
HELDOUT_READINGS = "held-out residual vs readings"
