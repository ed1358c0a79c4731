"""A virtual wear scenario for predictive maintenance (thesis 3.3.3 and Figure 3.12).

The bearing between the upper and the lower arm degrades over the months:
from month ``onset`` on, its radial stiffness and damping fall (the compliant
joints ``c2_slide_x`` and ``c2_slide_y``, vibrations of ``a2`` and ``b2``),
while its thrust stiffness (``c2_slide_z``, ``c2``) stays. Every month a
vibrational calibration is run (shaker tests at a few vibration postures, the
decomposition into the spectra of ``a2 b2 c2``) and recorded in the history
store; :meth:`calib.history.HistoryStore.flag_changes` must then flag the
radial parameters at the frequency where the change appears, early, and
neither the thrust parameter nor any healthy month.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from bench.dynamics import A4_VIBRATION_COMPLIANCE
from bench.robot.a4 import a4_nominal
from bench.vibration.session import vibration_session
from bench.vibration.session_decomposition import decompose_session, parameter_spectra
from bench.vibration.shaker_test import Excitation
from calib.history import ChangeFlag, open_store

__all__ = ["WearResult", "WearScenario", "run_wear_scenario"]

NAMES = ("a2", "b2", "c2")


@dataclass(frozen=True)
class WearScenario:
    """Settings of the scenario.

    Attributes
    ----------
    months : int
        Monthly sessions (months ``0 .. months - 1``, 0-based).
    onset : int
        First degraded month, 0-based (months before it are healthy).
    stiffness_loss, damping_loss : float
        Relative loss per degraded month of the radial bearing stiffness and damping.
    postures : tuple of int
        Static-plan postures of the monthly vibration tests.
    excitation : Excitation
    baseline : int or None
        Leading months that form the change detection's baseline (they are
        not tested); None: all healthy months (``onset``). A baseline shorter
        than ``onset`` leaves healthy months to test for false alarms.
    """

    months: int = 8
    onset: int = 4
    stiffness_loss: float = 0.15
    damping_loss: float = 0.2
    postures: tuple[int, ...] = (5, 17, 29)
    excitation: Excitation = field(
        default_factory=lambda: Excitation(period_s=2.0, n_periods=2, n_realizations=3)
    )
    baseline: int | None = None

    def __post_init__(self) -> None:
        k = self.onset if self.baseline is None else self.baseline
        if not 1 <= k <= self.onset:
            raise ValueError(f"baseline: 1 to onset ({self.onset}) months, got {k}")

    @property
    def baseline_months(self) -> int:
        """Leading months of the baseline (``baseline``, or ``onset`` when None)."""
        return self.onset if self.baseline is None else self.baseline


@dataclass(frozen=True)
class WearResult:
    """What the wear scenario found.

    Attributes
    ----------
    flags : tuple of ChangeFlag
        :meth:`calib.history.HistoryStore.flag_changes` against the first
        ``baseline`` months (which are not tested), in time order.
    onset : int
        First degraded month, 0-based.
    baseline : int
        Months in the baseline.
    sessions : int
        Sessions recorded.
    """

    flags: tuple[ChangeFlag, ...]
    onset: int
    baseline: int
    sessions: int


def _compliance(month: int, sc: WearScenario):
    worn = max(0, month - sc.onset + 1)
    out = []
    for c in A4_VIBRATION_COMPLIANCE:
        if c.name in ("c2_slide_x", "c2_slide_y"):
            c = replace(
                c,
                stiffness=c.stiffness * (1 - sc.stiffness_loss) ** worn,
                damping=c.damping * (1 - sc.damping_loss) ** worn,
            )
        out.append(c)
    return tuple(out)


def run_wear_scenario(
    store_path: str | Path,
    *,
    seed: int = 7,
    sc: WearScenario | None = None,
    progress: Callable[[str], None] | None = None,
) -> WearResult:
    """Simulate the monthly sessions into a history store and test it for changes.

    Parameters
    ----------
    store_path : str or Path
        History store (SQLite) to record into; created if missing.
    seed : int
    sc : WearScenario, optional
        Default :class:`WearScenario`.
    progress : callable, optional
        Called with ``"month <m>"`` before each month.

    Returns
    -------
    WearResult
    """
    sc = sc or WearScenario()
    rng = np.random.default_rng(seed)
    model = a4_nominal()
    store = open_store(store_path)
    for month in range(sc.months):
        if progress:
            progress(f"month {month + 1}")
        records = vibration_session(
            model,
            model,
            sc.postures,
            sc.excitation,
            rng,
            names=NAMES,
            compliance=_compliance(month, sc),
        )
        # residual-scatter standard errors: three realizations give the measured-noise ones
        # only 2 degrees of freedom per posture, too few for change thresholds that take the
        # std as known; the residual's (which also holds the posture-to-posture variation
        # of the truth, docs/decomposition.md) are conservative
        session = decompose_session(records, NAMES, measured_noise=False)
        store.record_session(
            model,
            taken_at=datetime(2027, 1 + month, 1, tzinfo=UTC),
            spectra=parameter_spectra(session, model),
            settings={"month": month, "seed": seed},
            label=f"month {month + 1}",
        )
    flags = store.flag_changes(model, baseline=sc.baseline_months)
    return WearResult(tuple(flags), sc.onset, sc.baseline_months, len(store.sessions(model)))
