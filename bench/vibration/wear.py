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
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.vibration.calibration import posture_jacobian, world_receptance
from bench.vibration.rig import EE_ACCELEROMETER, build_rig
from bench.vibration.shaker_test import Excitation, run_test
from calib.history import ParameterSpectrum, open_store
from calib.vibration.decompose import decompose
from calib.vibration.postures import stack_postures

__all__ = ["WearScenario", "run_wear_scenario"]

NAMES = ("a2", "b2", "c2")


@dataclass(frozen=True)
class WearScenario:
    """Settings of the scenario.

    Attributes
    ----------
    months : int
    onset : int
        First degraded month (months before it are healthy).
    stiffness_loss, damping_loss : float
        Relative loss per degraded month of the radial bearing stiffness and damping.
    postures : tuple of int
        Static-plan postures of the monthly vibration tests.
    excitation : Excitation
    """

    months: int = 8
    onset: int = 4
    stiffness_loss: float = 0.15
    damping_loss: float = 0.2
    postures: tuple[int, ...] = (5, 17, 29)
    excitation: Excitation = field(
        default_factory=lambda: Excitation(period_s=2.0, n_periods=2, n_realizations=3)
    )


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
) -> dict:
    """Simulate the monthly sessions into a history store and test it for changes."""
    sc = sc or WearScenario()
    rng = np.random.default_rng(seed)
    model = a4_nominal()
    plan = a4_posture_plan()
    store = open_store(store_path)
    for month in range(sc.months):
        if progress:
            progress(f"month {month + 1}")
        comp = _compliance(month, sc)
        Js, Ys, Ws, freq = [], [], [], None
        for k in sc.postures:
            rig = build_rig(model, plan[k - 1], accelerometers=EE_ACCELEROMETER, compliance=comp)
            t = run_test(rig, sc.excitation, rng)
            freq = t.frf.freq_hz[t.lines]
            Ys.append(world_receptance(t.frf.H[:, t.lines], t.accel_names, freq, rig))
            Ws.append(
                np.clip(
                    t.frf.coherence[:, t.lines][[t.accel_names.index(f"ee.{c}") for c in "xyz"]],
                    0,
                    1,
                )
            )
            Js.append(posture_jacobian(model, plan[k - 1], NAMES))
        X, Y, W = stack_postures(Js, Ys, Ws)
        dec = decompose(X, Y, weights=W, names=NAMES)
        spectra = []
        for n in NAMES:
            sd = dec.std[dec.index(n)]
            big = 1e3 * float(np.nanmax(np.abs(dec.spectrum(n))))
            spectra.append(
                ParameterSpectrum(
                    n,
                    freq,
                    np.nan_to_num(dec.spectrum(n)),
                    np.where(np.isfinite(sd) & (sd > 0), sd, big),
                    "m/N",
                )
            )
        store.record_session(
            model,
            taken_at=datetime(2027, 1 + month, 1, tzinfo=UTC),
            spectra=spectra,
            settings={"month": month, "seed": seed},
            label=f"month {month + 1}",
        )
    flags = store.flag_changes(model, baseline=sc.onset)
    return {
        "flags": [(f.taken_at, f.parameter, f.freq_hz, f.z) for f in flags],
        "onset": sc.onset,
        "sessions": len(store.sessions(model)),
    }
