"""One wear scenario as a study task: detection delay and false alarms of the change flags.

Runs :func:`bench.vibration.wear.run_wear_scenario` (monthly vibrational
calibrations of the A4 into a history store, the radial bearing degrading
from month ``onset``) in a temporary store and reads its flags. The default
scenario of ``calbench wear`` (eight months, three postures, three
realizations of two periods) takes minutes; a study task is scaled down
(:data:`bench.study.spec.WEAR_SETTINGS`: six months, two postures, two
realizations) to about a minute on this machine, so a wear study of a few
dozen tasks fits in minutes on two cores. The baseline is shorter than the
healthy period, so the healthy months after it measure the false-alarm rate.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from bench.study.design import Task
from bench.study.records import WearMetrics

__all__ = ["RADIAL", "THRUST", "run_wear_task"]

#: the parameters the worn bearing moves, and the one it does not
RADIAL = ("a2", "b2")
THRUST = "c2"


def run_wear_task(task: Task) -> WearMetrics:
    """Run one wear scenario.

    Parameters
    ----------
    task : Task
        Of kind ``"wear"`` (settings: :data:`bench.study.spec.WEAR_SETTINGS`).

    Returns
    -------
    WearMetrics
    """
    from bench.vibration.shaker_test import Excitation
    from bench.vibration.wear import WearScenario, run_wear_scenario

    s = task.settings
    sc = WearScenario(
        months=s["months"],
        onset=s["onset"],
        stiffness_loss=s["stiffness_loss"],
        damping_loss=s["damping_loss"],
        postures=tuple(s["postures"]),
        excitation=Excitation(
            period_s=s["period_s"], n_periods=s["n_periods"], n_realizations=s["n_realizations"]
        ),
        baseline=s["baseline"],
    )
    # the noise stream leaves out the wear rates: every loss level of a replicate
    # sees the same instrument noise (common random numbers)
    keys = [k for k in s if k not in ("stiffness_loss", "damping_loss")]
    seed = int(task.rng("noise", keys).integers(2**62))
    with tempfile.TemporaryDirectory(prefix="calbench-wear-") as tmp:
        result = run_wear_scenario(Path(tmp) / "wear.sqlite", seed=seed, sc=sc)
    by_month: dict[int, set[str]] = {}
    for f in result.flags:
        by_month.setdefault(f.taken_at.month - 1, set()).add(f.parameter)
    worn = [m for m in range(sc.onset, sc.months) if by_month.get(m, set()) & set(RADIAL)]
    first = worn[0] if worn else -1
    healthy = range(sc.baseline_months, sc.onset)
    return WearMetrics(
        detected=bool(worn),
        detection_month=first,
        detection_delay=first - sc.onset if worn else -1,
        healthy_tested=len(healthy),
        false_alarms=sum(1 for m in healthy if by_month.get(m)),
        thrust_flags=sum(1 for f in result.flags if f.parameter == THRUST),
    )
