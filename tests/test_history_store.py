"""The history store stays small: its size per session, the migration of version-2 stores,
and the change statistics of the reduced records against full precision.

Version 3 keeps the parameter spectra at the precision of the measurement
(:mod:`calib.history.encoding`); the change tests must give the same decisions
as with the full-precision spectra, within the derived rounding bound of each
statistic, on the wear scenario (slow) and on synthetic histories with a
resonance drop (default).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from calib.errors import CalibInputError
from calib.history import (
    MIGRATIONS,
    SCHEMA_VERSION,
    ParameterSpectrum,
    RobotInfo,
    change_z,
    open_store,
    spectrum_threshold,
)
from calib.history.changes import spectrum_flags
from calib.history.encoding import QUANTUM_BITS, quantization_bound
from calib.io import read_measurements, read_model
from calib.static.identify import identify
from calib.static.results import result_record

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "bench" / "examples" / "a4"
T0 = datetime(2027, 1, 1, tzinfo=UTC)
#: the lines of a ``calbench run`` session: 4 s periods, 2 .. 100 Hz
RUN_LINES_HZ = np.arange(8, 401) * 0.25


@pytest.fixture(scope="module")
def a4():
    model = read_model(EXAMPLE / "model.toml")
    rec = result_record(identify(model, read_measurements(EXAMPLE / "data.csv", model)))
    return model, json.loads(json.dumps(rec))


def run_like_spectra(rng, freq_hz=RUN_LINES_HZ) -> list[ParameterSpectrum]:
    """Three spectra shaped like a run's a2, b2, c2: resonances in m/N, 1-30 % noise."""
    out = []
    for name, modes in (("a2", (8.7, 25.9)), ("b2", (15.1, 47.7)), ("c2", (31.0, 71.1))):
        r = freq_hz / np.array(modes)[:, None]
        clean = np.sum(1e-7 / (1 - r**2 + 0.04j * r), axis=0)
        std = np.abs(clean) * rng.uniform(0.01, 0.3, freq_hz.size) + 1e-10
        noise = rng.normal(size=(2, freq_hz.size)) * std / math.sqrt(2)
        out.append(ParameterSpectrum(name, freq_hz, clean + noise[0] + 1j * noise[1], std, "m/N"))
    return out


# -- a version-2 writer (the layout before this change), for sizes and migrations ------


def write_v2(path: Path, robot: RobotInfo, sessions) -> None:
    """A store as version 2 wrote it: float64 BLOBs per spectrum row, the record as text."""
    con = sqlite3.connect(path, isolation_level=None)
    con.execute("PRAGMA journal_mode = WAL")
    con.execute("PRAGMA application_id = 1130449986")
    for script in MIGRATIONS[:2]:
        con.executescript(script)
    con.execute("PRAGMA user_version = 2")
    con.execute("BEGIN")
    con.execute(
        "INSERT INTO robots VALUES (1, ?, ?, ?, ?, ?, ?)",
        (
            robot.name,
            robot.joints,
            robot.length_unit,
            robot.angle_unit,
            json.dumps(robot.parameter_names),
            json.dumps(robot.parameter_units),
        ),
    )
    for sid, (taken, rec, spectra) in enumerate(sessions, start=1):
        con.execute(
            "INSERT INTO sessions VALUES (?, 1, ?, ?, 'v2', NULL, '{}', ?)",
            (sid, taken, taken, None if rec is None else json.dumps(rec)),
        )
        for p in (rec or {}).get("parameters", []):
            con.execute(
                "INSERT INTO estimates VALUES (?, ?, ?, ?, ?, ?)",
                (sid, p["name"], p["number"], p["unit"], p["estimate"], p["std"]),
            )
        for sp in spectra:
            con.execute(
                "INSERT INTO spectra VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    sid,
                    sp.name,
                    sp.unit,
                    len(sp.freq_hz),
                    sp.freq_hz.astype("<f8").tobytes(),
                    sp.value.real.astype("<f8").tobytes(),
                    sp.value.imag.astype("<f8").tobytes(),
                    sp.std.astype("<f8").tobytes(),
                ),
            )
    con.execute("COMMIT")
    con.close()


def assert_at_measurement_precision(got: ParameterSpectrum, given: ParameterSpectrum) -> None:
    assert np.array_equal(got.freq_hz, given.freq_hz) and got.unit == given.unit
    assert np.array_equal(got.std, given.std.astype(np.float32).astype(float))
    half_step = got.std * 2.0 ** -(QUANTUM_BITS + 1)
    for part in ("real", "imag"):
        err = np.abs(getattr(got.value, part) - getattr(given.value, part))
        assert np.all(err <= half_step * (1 + 1e-12))


def per_session_bytes(path: Path, write, n: int) -> float:
    """Growth of the file per session: (size after n - size after 1) / (n - 1)."""
    write(path, 1)
    first = os.path.getsize(path)
    write(path, n)
    return (os.path.getsize(path) - first) / (n - 1)


# -- size per session ----------------------------------------------------------------------


def test_a_run_shaped_session_is_small_and_smaller_than_before(tmp_path, a4):
    model, rec = a4
    info = RobotInfo.from_model(model)
    rng = np.random.default_rng(20261217)
    sessions = [
        ((T0 + timedelta(days=7 * i)).strftime("%Y-%m-%dT%H:%M:%S.%fZ"), rec, run_like_spectra(rng))
        for i in range(12)
    ]

    def v3(path, n):
        with open_store(path) as store:
            done = len(store.sessions(info.name)) if store.robots() else 0
            for taken, r, sp in sessions[done:n]:
                store.record_session(info, taken_at=taken, result_record=r, spectra=sp)

    def v2(path, n):
        path.unlink(missing_ok=True)
        write_v2(path, info, sessions[:n])

    new = per_session_bytes(tmp_path / "v3.sqlite", v3, 12)
    old = per_session_bytes(tmp_path / "v2.sqlite", v2, 12)
    assert new <= 1_000_000  # the bound, with a wide margin
    assert new < 0.5 * old  # version 3 holds the same sessions in less than half
    with open_store(tmp_path / "v3.sqlite") as store:  # and nothing of them is lost
        last = store.sessions(info.name)[-1]
        assert store.result_record(last.id) == rec
        for got, given in zip(store.spectra(last.id).values(), sessions[-1][2], strict=True):
            assert_at_measurement_precision(got, given)


README_SIZE = re.compile(
    r"a `calbench run` session adds (?P<new>[\d.]+) kB to the store \(it added (?P<old>[\d.]+) kB"
)


def readme_store_text() -> str:
    text = (ROOT / "README.md").read_text()
    return " ".join(text.split())


def test_readme_states_the_size_per_session_and_its_consequences():
    text = readme_store_text()
    m = README_SIZE.search(text)
    assert m, "README: the size per session of a calbench run"
    new, old = float(m["new"]), float(m["old"])
    assert new <= 1000 and new < old
    # a fleet of 100 robots calibrated weekly, from the stated size per session
    fleet = re.search(r"100 robots calibrated weekly that is (\d+) MB a year", text)
    assert fleet and int(fleet[1]) == round(100 * 52 * new / 1000)
    # the rounding as encoding.py does it, and the variance it adds (uniform error of
    # one step on each part: step^2 / 12 against std^2 / 2)
    step = 2**-QUANTUM_BITS
    assert f"in steps of 1/{2**QUANTUM_BITS} of it" in text
    assert f"to 1/{2 ** (QUANTUM_BITS + 1)} of its standard error" in text
    added = re.search(r"adds ([\d.e-]+) of its variance", text)
    assert added and float(added[1]) == pytest.approx(step**2 / 12 / 0.5, rel=0.05)
    assert f"`q = 2^-{QUANTUM_BITS} / sqrt(2)`" in text


@pytest.mark.slow
def test_size_per_session_of_a_real_calbench_run_matches_the_readme(tmp_path):
    """``calbench run`` (its defaults) once, its session recorded again 9 times: kB per session."""
    from bench.pipeline import run_all

    store = tmp_path / "history.sqlite"
    run_all(tmp_path / "run", history=store)
    with open_store(store) as s:
        (info,) = s.robots()
        (ses,) = s.sessions(info.name)
        rec, spectra = s.result_record(ses.id), list(s.spectra(ses.id).values())
        raw = s.raw_files(ses.id)
    # the run's FRF files are referenced by content, not stored
    frf = sorted((tmp_path / "run" / "vibration").glob("posture-*.npz"))
    assert [r.name for r in raw] == [p.name for p in frf] and len(raw) == 12
    assert all(r.matches() for r in raw)
    # the first session's spectra at full precision are gone; the reduced ones, recorded
    # again, round to themselves: the size is that of a fresh session
    sessions = [
        (ses.taken_at + timedelta(days=7 * i), rec, spectra, ses.settings, ses.label)
        for i in range(10)
    ]

    def v3(path, n):
        if n == 1:
            path.unlink(missing_ok=True)
        with open_store(path) as st:
            done = len(st.sessions(info.name)) if st.robots() else 0
            for taken, r, sp, settings, label in sessions[done:n]:
                st.record_session(
                    info,
                    taken_at=taken,
                    result_record=r,
                    spectra=sp,
                    settings=settings,
                    label=label,
                    raw_files=raw,
                )

    def v2(path, n):
        path.unlink(missing_ok=True)
        fmt = "%Y-%m-%dT%H:%M:%S.%fZ"
        write_v2(path, info, [(t.strftime(fmt), r, sp) for t, r, sp, *_ in sessions[:n]])

    new = per_session_bytes(tmp_path / "v3.sqlite", v3, 10) / 1000
    old = per_session_bytes(tmp_path / "v2.sqlite", v2, 10) / 1000
    print(f"calbench run session: {new:.1f} kB (version 2: {old:.1f} kB)")  # pytest -s
    text = readme_store_text()
    m = README_SIZE.search(text)
    assert m
    assert new == pytest.approx(float(m["new"]), rel=0.1), new
    assert old == pytest.approx(float(m["old"]), rel=0.1), old
    raw = sum(p.stat().st_size for p in (tmp_path / "run" / "vibration").glob("*.npz")) / 1e6
    stated = re.search(r"\(`vibration/\*\.npz`, ([\d.]+) MB\)", text)
    assert stated and raw == pytest.approx(float(stated[1]), rel=0.1), raw


# -- migration ---------------------------------------------------------------------------


def test_migration_from_v2_reencodes_and_compacts(tmp_path, a4):
    model, rec = a4
    info = RobotInfo.from_model(model)
    rng = np.random.default_rng(3)
    sessions = [
        (f"2026-0{1 + i}-01T00:00:00.000000Z", rec if i % 2 == 0 else None, run_like_spectra(rng))
        for i in range(6)
    ]
    path = tmp_path / "v2.sqlite"
    write_v2(path, info, sessions)
    size_v2 = path.stat().st_size
    with open_store(path) as store:
        assert store.version == SCHEMA_VERSION == 3
        assert store.integrity_check() == "ok"
        got = store.sessions(info.name)
        assert [s.id for s in got] == [1, 2, 3, 4, 5, 6]
        assert [s.has_static for s in got] == [True, False] * 3
        assert all(s.spectra == ("a2", "b2", "c2") for s in got)  # the recorded order
        for s, (_t, r, spectra) in zip(got, sessions, strict=True):
            assert store.result_record(s.id) == r  # records exactly
            for sp_got, sp in zip(store.spectra(s.id).values(), spectra, strict=True):
                assert_at_measurement_precision(sp_got, sp)
        assert store._conn.execute("SELECT count(*) FROM grids").fetchone()[0] == 1
        # a new session is checked against the migrated lines
        sid = store.record_session(info, taken_at=T0, spectra=run_like_spectra(rng))
        assert store.spectra(sid)["a2"].freq_hz.size == RUN_LINES_HZ.size
        with pytest.raises(CalibInputError, match="resample to the stored lines"):
            store.record_session(
                info,
                taken_at=T0 + timedelta(days=1),
                spectra=run_like_spectra(rng, RUN_LINES_HZ[1:]),
            )
    assert path.stat().st_size < 0.6 * size_v2  # compacted, not only re-encoded


MIGRATION_KILL_SCRIPT = """
import pathlib, sys, time
import calib.history.encoding as enc
n, pack = enc.SQL_FUNCTIONS["calbench_pack"]
def slow_pack(*a):
    pathlib.Path(sys.argv[2]).write_text("migrating")
    time.sleep(120)
enc.SQL_FUNCTIONS["calbench_pack"] = (n, slow_pack)
from calib.history import open_store
open_store(sys.argv[1])
"""


def test_a_migration_killed_midway_leaves_the_v2_store_intact(tmp_path, a4):
    model, rec = a4
    info = RobotInfo.from_model(model)
    rng = np.random.default_rng(8)
    sessions = [
        (f"2026-0{1 + i}-01T00:00:00.000000Z", rec, run_like_spectra(rng)) for i in range(3)
    ]
    path, marker = tmp_path / "v2.sqlite", tmp_path / "marker"
    write_v2(path, info, sessions)
    proc = subprocess.Popen(
        [sys.executable, "-c", MIGRATION_KILL_SCRIPT, str(path), str(marker)],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        deadline = time.monotonic() + 60
        while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert marker.exists(), "the migration did not start"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(10)
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA user_version").fetchone()[0] == 2  # nothing half-migrated
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
    with open_store(path) as store:  # the next opener migrates it
        assert store.version == 3 and len(store.sessions(info.name)) == 3
        for s, (_t, r, spectra) in zip(store.sessions(info.name), sessions, strict=True):
            assert store.result_record(s.id) == r
            for got, sp in zip(store.spectra(s.id).values(), spectra, strict=True):
                assert_at_measurement_precision(got, sp)


# -- the change statistics: reduced records against full precision --------------------------


@pytest.mark.parametrize("k", [1, 2, 4])
def test_the_rounding_bound_holds_and_is_nearly_reached_by_the_worst_rounding(k):
    """One line, equal stds: every baseline value rounds away from the session's by half a
    step on both parts (k > 1: a spread of +-1.5 std, so R > 1, each value rounding away
    from the baseline mean, which makes R grow), the session's value away from them.

    With one baseline session the bound (2 q) is nearly reached (sqrt(2) q); with more the
    R term of the bound is a worst case over directions this case does not align."""
    from calib.history.encoding import decode_spectrum, encode_spectrum

    s, step = 1.0, 2.0**-QUANTUM_BITS
    eps = 1e-6
    sign = np.array([1.0, -1.0] * (k // 2) + [-1.0] * (k % 2))
    n = np.round(1.5 * sign * s / step)
    base = (n - sign * (0.5 - eps)) * step  # stored as n: rounded by sign * step / 2
    x_s = 5.0 * s + (0.5 + eps) * step  # stored one step up: rounded up
    x = np.concatenate([base, [x_s]]) * (1 + 1j)
    std = np.full(x.shape, s)
    value, std_q = decode_spectrum(*encode_spectrum(x, std), x.size, "test")
    assert np.allclose(np.abs(value - x), step / 2 * math.sqrt(2), rtol=1e-5, atol=0)
    z, *_ = change_z(x[:, None], std[:, None], baseline=k, pool_scatter=True)
    z_q, *_ = change_z(value[:, None], std_q[:, None], baseline=k, pool_scatter=True)
    dz, bound = abs(z_q[0, 0] - z[0, 0]), quantization_bound(z[0, 0], k)
    assert dz <= bound
    if k == 1:
        assert dz >= 0.6 * bound  # nearly reached: the bound is not loose here


def compare_change_statistics(store, robot, full: dict, baseline: int) -> dict:
    """Every spectrum line's z from the store against full precision, and the flags.

    ``full`` maps each spectrum name to its full-precision spectra in time order (one per
    session, all sessions having all names). Returns counts for the caller's checks.
    """
    sessions = store.sessions(robot)
    ids = [s.id for s in sessions]
    taken_at = {s.id: s.taken_at for s in sessions}
    n_lines = sum(specs[0].freq_hz.size for specs in full.values())
    c = spectrum_threshold(n_lines, 0.01)
    worst, near, tested = 0.0, np.inf, 0
    for name, specs in full.items():
        z_full, *_ = change_z(
            np.array([p.value for p in specs]),
            np.array([p.std for p in specs]),
            baseline=baseline,
            pool_scatter=True,
        )
        _t, _f, value, std = store.spectra_history(robot, name)
        z_red, *_ = change_z(value, std, baseline=baseline, pool_scatter=True)
        assert np.array_equal(np.isnan(z_full), np.isnan(z_red))
        ok = np.isfinite(z_full)
        dz = np.abs(z_red - z_full)[ok]
        bound = quantization_bound(z_full, baseline)[ok]
        assert np.all(dz <= bound), (name, float(np.max(dz / bound)))
        assert np.array_equal(z_red[ok] > c, z_full[ok] > c)  # the same decision on every line
        worst = max(worst, float(np.max(dz)))
        near = min(near, float(np.min(np.abs(z_full[ok] - c))))
        tested += int(ok.sum())
    histories = {name: (ids, specs) for name, specs in full.items()}
    flags_full = spectrum_flags(histories, taken_at, baseline=baseline, alpha=0.01)
    flags_red = store.flag_changes(robot, baseline=baseline)
    assert [(f.session_id, f.parameter, f.freq_hz) for f in flags_red] == [
        (f.session_id, f.parameter, f.freq_hz) for f in flags_full
    ]
    for fr, ff in zip(flags_red, flags_full, strict=True):
        assert abs(fr.z - ff.z) <= quantization_bound(ff.z, baseline)
        assert fr.threshold == ff.threshold
    return {
        "flags": len(flags_full),
        "worst_dz": worst,
        "closest_to_threshold": near,
        "lines": tested,
    }


def test_reduced_records_give_the_change_decisions_of_full_precision(tmp_path, a4):
    """Synthetic histories: a resonance of b2 drops by 30 % from session 7 on."""
    model, _rec = a4
    info = RobotInfo.from_model(model)
    rng = np.random.default_rng(12)
    full: dict[str, list[ParameterSpectrum]] = {"a2": [], "b2": [], "c2": []}
    with open_store(tmp_path / "h.sqlite") as store:
        for i in range(9):
            spectra = run_like_spectra(rng)
            if i >= 6:  # the drop, with the same noise realization
                sp = spectra[1]
                r = RUN_LINES_HZ / 15.1
                drop = -0.3 * 1e-7 / (1 - r**2 + 0.04j * r)
                spectra[1] = ParameterSpectrum(
                    sp.name, sp.freq_hz, sp.value + drop, sp.std, sp.unit
                )
            for sp in spectra:
                full[sp.name].append(sp)
            store.record_session(info, taken_at=T0 + timedelta(days=i), spectra=spectra)
        for k in (1, 3):
            got = compare_change_statistics(store, info.name, full, baseline=k)
            assert got["flags"] >= 2 and got["lines"] == 3 * RUN_LINES_HZ.size * (9 - k)
            assert got["worst_dz"] < 0.05


@pytest.mark.slow
def test_wear_scenario_reduced_records_give_the_decisions_of_full_precision(tmp_path, monkeypatch):
    """The wear scenario's monthly spectra as the session code made them, against the store."""
    import bench.vibration.wear as wear

    captured: list = []

    def keep(session, model):
        out = wear_spectra(session, model)
        captured.append(out)
        return out

    wear_spectra = wear.parameter_spectra
    monkeypatch.setattr(wear, "parameter_spectra", keep)
    sc = wear.WearScenario(baseline=2)
    result = wear.run_wear_scenario(tmp_path / "wear.sqlite", seed=7, sc=sc)
    assert len(captured) == sc.months
    full = {sp.name: [] for sp in captured[0]}
    for month in captured:
        assert [sp.name for sp in month] == list(full)
        for sp in month:
            full[sp.name].append(sp)
    with open_store(tmp_path / "wear.sqlite") as store:
        for k in (2, 4):
            got = compare_change_statistics(store, "GE A4", full, baseline=k)
            print(f"wear scenario, baseline {k}: {got}")  # shown with pytest -s
            assert got["flags"] > 0
        flags = store.flag_changes("GE A4", baseline=2)
    assert [(f.session_id, f.parameter, f.freq_hz) for f in flags] == [
        (f.session_id, f.parameter, f.freq_hz) for f in result.flags
    ]


def test_spectra_beyond_the_quantized_range_are_kept_exactly(tmp_path, a4):
    """More than 2**21 standard errors from zero, or a std outside float32: encoding f8."""
    model, _rec = a4
    info = RobotInfo.from_model(model)
    f = np.arange(1.0, 11.0)
    ordinary = ParameterSpectrum("a2", f, np.full(10, 1.0 + 1j), np.full(10, 0.01), "m/N")
    precise = ParameterSpectrum("b2", f, np.full(10, 1.0 + 1j), np.full(10, 2.0**-22), "m/N")
    tiny = ParameterSpectrum("c2", f, np.full(10, 1e-42 + 0j), np.full(10, 1e-40), "m/N")
    with open_store(tmp_path / "h.sqlite") as store:
        sid = store.record_session(info, taken_at=T0, spectra=[ordinary, precise, tiny])
        enc = dict(store._conn.execute("SELECT name, encoding FROM spectra").fetchall())
        assert enc == {"a2": f"q{QUANTUM_BITS}", "b2": "f8", "c2": "f8"}
        got = store.spectra(sid)
        assert_at_measurement_precision(got["a2"], ordinary)
        for sp in (precise, tiny):
            assert np.array_equal(got[sp.name].value, sp.value)
            assert np.array_equal(got[sp.name].std, sp.std)
