"""Tests of :mod:`calib.history`: the SQLite session store, its safety, change detection,
the trend plot and the ``calbench history`` command."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import multiprocessing
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from bench.cli.main import main as calbench
from calib.errors import CalibInputError
from calib.history import (
    MIGRATIONS,
    SCHEMA_VERSION,
    ParameterSpectrum,
    RobotInfo,
    change_z,
    open_store,
    plot_trends,
    spectrum_threshold,
    static_threshold,
)
from calib.io import read_measurements, read_model
from calib.static.identify import identify
from calib.static.results import result_record

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "bench" / "examples" / "a4"
T0 = datetime(2026, 3, 2, 7, 15, tzinfo=UTC)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def a4():
    """The A4 example model and the calbench-result/1 record of its identification."""
    model = read_model(EXAMPLE / "model.toml")
    rec = result_record(identify(model, read_measurements(EXAMPLE / "data.csv", model)))
    return model, json.loads(json.dumps(rec))


def synthetic_record(template: dict, values, std) -> dict:
    """``template`` with every parameter estimated: the given values and stds, no correlation."""
    rec = copy.deepcopy(template)
    for p, v, s in zip(rec["parameters"], values, std, strict=True):
        p.update(estimate=float(v), std=float(s), estimated=True, identifiable=True)
    names = [p["name"] for p in rec["parameters"]]
    rec["correlation"] = {"names": names, "matrix": np.eye(len(names)).tolist()}
    return rec


FREQ_HZ = np.round(np.arange(2.0, 30.0 + 1e-9, 0.1), 10)  # 281 lines
MODES_HZ = (4.8, 12.5)
ZETA = 0.02


def resonances(gains, freq_hz=FREQ_HZ) -> np.ndarray:
    """Sum of two receptance-like resonances, ``g / (1 - (f/fn)^2 + 2j zeta f/fn)``."""
    r = freq_hz / np.array(MODES_HZ)[:, None]
    return np.sum(np.asarray(gains)[:, None] / (1 - r**2 + 2j * ZETA * r), axis=0)


def noisy_spectra(rng, gains: dict, std: float) -> list[ParameterSpectrum]:
    """Spectra of named parameters with circular complex noise of complex std ``std``."""
    out = []
    for name, g in gains.items():
        noise = rng.normal(size=(2, FREQ_HZ.size)) * std / math.sqrt(2)
        value = resonances(g) + noise[0] + 1j * noise[1]
        out.append(ParameterSpectrum(name, FREQ_HZ, value, np.full(FREQ_HZ.size, std), "deg/N"))
    return out


# -- round trip and schema -------------------------------------------------------------


def test_round_trip_of_a_session(tmp_path, a4):
    model, rec = a4
    rng = np.random.default_rng(1)
    spectra = noisy_spectra(rng, {"theta02": (1.0, 0.3), "beta2": (0.2, 0.5)}, 0.01)
    settings = {"cma": {"noise_in": 0.001, "probe": "ball"}, "temperature_c": 21.5}
    path = tmp_path / "history.sqlite"
    with open_store(path) as store:
        sid = store.record_session(
            model,
            taken_at="2026-03-02T08:15:00+01:00",
            result_record=rec,
            spectra=spectra,
            settings=settings,
            label="run I",
            code_version="0.1.0+test",
        )
    with open_store(path) as store:  # reopened: the data are on disk
        assert store.version == SCHEMA_VERSION == 3
        assert store.integrity_check() == "ok"
        (s,) = store.sessions("GE A4")
        assert (s.id, s.robot, s.taken_at, s.label) == (sid, "GE A4", T0, "run I")
        assert s.code_version == "0.1.0+test" and s.settings == settings
        assert s.has_static and s.spectra == ("theta02", "beta2")
        assert abs(s.recorded_at - datetime.now(UTC)) < timedelta(minutes=5)
        assert store.result_record(sid) == rec
        assert store.robot(model) == RobotInfo.from_model(model)

        est = store.estimates(sid)
        assert [e.name for e in est] == list(model.parameter_names)
        for e, p in zip(est, rec["parameters"], strict=True):
            assert (e.number, e.unit, e.value, e.std) == (
                p["number"],
                p["unit"],
                p["estimate"],
                p["std"],
            )

        names, cov = store.covariance(sid)
        std = {p["name"]: p["std"] for p in rec["parameters"]}
        s_est = np.array([std[n] for n in rec["correlation"]["names"]])
        expected = np.array(rec["correlation"]["matrix"]) * np.outer(s_est, s_est)
        assert names == tuple(rec["correlation"]["names"])
        assert cov.dtype == np.float64 and np.array_equal(cov, expected)
        assert np.allclose(np.diag(cov), s_est**2, rtol=1e-12, atol=0)

        got = store.spectra(sid)
        assert list(got) == ["theta02", "beta2"]
        for sp in spectra:
            g = got[sp.name]
            assert np.array_equal(g.freq_hz, sp.freq_hz) and g.unit == "deg/N"
            assert_stored_at_measurement_precision(g, sp)

        t, value, sd = store.parameter_history("GE A4", "a1")
        assert t.dtype == np.dtype("datetime64[us]") and t[0] == np.datetime64("2026-03-02T07:15")
        assert value[0] == std_free(rec, "a1", "estimate") and sd[0] == std["a1"]
        _t, _v, sd_fixed = store.parameter_history("GE A4", "alpha1")  # not identifiable
        assert np.isnan(sd_fixed[0])
        t, f, z, zs = store.spectra_history(model, "beta2")
        assert z.shape == zs.shape == (1, FREQ_HZ.size) and np.array_equal(f, FREQ_HZ)
        assert np.array_equal(z[0], got["beta2"].value) and np.array_equal(zs[0], got["beta2"].std)

    con = sqlite3.connect(path)
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_schema WHERE type='table'")}
    assert tables == {
        "robots",
        "sessions",
        "estimates",
        "covariance",
        "grids",
        "spectra",
        "raw_files",
    }
    assert con.execute("SELECT count(*) FROM grids").fetchone()[0] == 1  # the lines once
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    n_blob = con.execute("SELECT n, length(matrix) FROM covariance").fetchone()
    assert n_blob == (24, 24 * 24 * 8)  # little-endian float64, shape in a column
    con.close()


def assert_stored_at_measurement_precision(got: ParameterSpectrum, given: ParameterSpectrum):
    """The store's contract (calib.history.encoding): std to float32, each part of the
    value to half a step of std * 2**-10 (the stored std's step)."""
    assert np.array_equal(got.std, given.std.astype(np.float32).astype(float))
    half_step = got.std * 2.0**-11
    assert np.all(np.abs(got.value.real - given.value.real) <= half_step * (1 + 1e-12))
    assert np.all(np.abs(got.value.imag - given.value.imag) <= half_step * (1 + 1e-12))
    assert not np.array_equal(got.value, given.value)  # rounded indeed: the contract is tested


def std_free(rec: dict, name: str, key: str):
    return next(p[key] for p in rec["parameters"] if p["name"] == name)


# -- refusals --------------------------------------------------------------------------


def test_refusals_name_what_differs(tmp_path, a4):
    model, rec = a4
    store = open_store(tmp_path / "h.sqlite")
    store.record_session(model, taken_at=T0, result_record=rec)

    def refused(match, robot=model, **kw):
        kw.setdefault("taken_at", T0 + timedelta(days=1))
        kw.setdefault("result_record", rec)
        with pytest.raises(CalibInputError, match=match):
            store.record_session(robot, **kw)

    other = dataclasses.replace(model, joints="RRRR")  # another robot, the same name
    refused(r"robot 'GE A4' differs .* joints 'RRRR' given, 'RRPR' stored", robot=other)
    with_sites = dataclasses.replace(
        model, sites=tuple(dataclasses.replace(s, estimate=True) for s in model.sites)
    )
    refused(r"parameter names differ \(extra ball1\.x, ball1\.y", robot=with_sites)
    refused(
        r"length unit 'mm' given, 'in' stored", robot=dataclasses.replace(model, length_unit="mm")
    )
    refused(
        r"joints 'RRRR' given",
        robot=other,
        result_record=None,
        spectra=noisy_spectra(np.random.default_rng(0), {"a2": (1, 1)}, 0.1),
    )

    short = copy.deepcopy(rec)
    short["parameters"] = short["parameters"][:-1]
    refused(
        r"result_record does not belong to robot 'GE A4': parameter names differ \(missing k4\)",
        result_record=short,
    )
    mm = copy.deepcopy(rec)
    mm["units"]["length"] = "mm"
    refused(r"length unit 'mm' in the record, 'in' for the robot", result_record=mm)
    deg = copy.deepcopy(rec)
    next(p for p in deg["parameters"] if p["name"] == "theta03")["unit"] = "deg"
    refused(r"parameter units differ .*theta03 'deg' vs 'in'", result_record=deg)
    refused(r"format 'other/1'", result_record={**rec, "format": "other/1"})

    refused(
        r"already has a session taken at 2026-03-02T07:15:00\.000000Z",
        taken_at="2026-03-02T09:15:00+02:00",
    )
    refused(r"taken_at: .* has no time zone", taken_at=datetime(2026, 3, 5))
    refused(r"not an ISO-8601", taken_at="yesterday")
    refused(r"needs a result_record or spectra", result_record=None)
    refused(r"settings: not storable as JSON", settings={"gain": float("nan")})

    sp = noisy_spectra(np.random.default_rng(0), {"a2": (1.0, 1.0)}, 0.1)
    store.record_session(model, taken_at=T0 + timedelta(days=2), spectra=sp)
    coarse = ParameterSpectrum("a2", FREQ_HZ[::2], sp[0].value[::2], sp[0].std[::2], "deg/N")
    refused(
        r"spectrum 'a2': 141 lines .* stored sessions have 281 lines",
        spectra=[coarse],
        result_record=None,
    )
    refused(
        r"spectrum 'a2': unit 'm/N' given, 'deg/N' stored",
        result_record=None,
        spectra=[dataclasses.replace(sp[0], unit="m/N")],
    )
    with pytest.raises(CalibInputError, match="std must be finite and > 0"):
        ParameterSpectrum("a2", FREQ_HZ, sp[0].value, np.zeros(FREQ_HZ.size))
    with pytest.raises(CalibInputError, match="robot 'KUKA' is not in the store"):
        store.sessions("KUKA")
    with pytest.raises(CalibInputError, match="'zz' is not a parameter"):
        store.parameter_history("GE A4", "zz")

    assert [s.taken_at for s in store.sessions("GE A4")] == [T0, T0 + timedelta(days=2)]
    assert store.integrity_check() == "ok"
    store.close()


def test_files_that_are_not_stores_are_refused(tmp_path):
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database, just text of some length\n" * 100)
    with pytest.raises(CalibInputError, match="not a usable SQLite store"):
        open_store(text)
    foreign = tmp_path / "foreign.sqlite"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    with pytest.raises(CalibInputError, match="not a calbench history store"):
        open_store(foreign)
    con = sqlite3.connect(foreign)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"  # left as it was
    con.close()
    newer = tmp_path / "newer.sqlite"
    open_store(newer).close()
    con = sqlite3.connect(newer)
    con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    con.close()
    with pytest.raises(CalibInputError, match=f"store version {SCHEMA_VERSION + 1} is newer"):
        open_store(newer)
    with pytest.raises(CalibInputError, match="folder does not exist"):
        open_store(tmp_path / "missing" / "h.sqlite")


# -- migration -------------------------------------------------------------------------


def test_migration_from_v1_keeps_the_data(tmp_path, a4):
    model, rec = a4
    info = RobotInfo.from_model(model)
    path = tmp_path / "v1.sqlite"
    con = sqlite3.connect(path)
    con.executescript(MIGRATIONS[0])
    con.execute("PRAGMA user_version = 1")
    con.execute(
        "INSERT INTO robots VALUES (1, ?, ?, ?, ?, ?, ?)",
        (
            info.name,
            info.joints,
            info.length_unit,
            info.angle_unit,
            json.dumps(info.parameter_names),
            json.dumps(info.parameter_units),
        ),
    )
    con.execute(
        "INSERT INTO sessions VALUES (7, 1, '2025-11-20T10:00:00.000000Z', "
        "'2025-11-20T12:00:00.000000Z', '0.0.9', 'old run', '{\"cma\": \"v1\"}', ?)",
        (json.dumps(rec),),
    )
    con.executemany(
        "INSERT INTO estimates VALUES (7, ?, ?, ?, ?, ?)",
        [(p["name"], p["number"], p["unit"], p["estimate"], p["std"]) for p in rec["parameters"]],
    )
    con.commit()
    assert {r[0] for r in con.execute("SELECT name FROM sqlite_schema")} >= {"robots", "sessions"}
    con.close()

    with open_store(path) as store:
        assert store.version == SCHEMA_VERSION
        (s,) = store.sessions("GE A4")
        assert (s.id, s.label, s.code_version, s.settings) == (7, "old run", "0.0.9", {"cma": "v1"})
        assert s.taken_at == datetime(2025, 11, 20, 10, tzinfo=UTC)
        assert store.result_record(7) == rec
        assert [e.value for e in store.estimates(7)] == [p["estimate"] for p in rec["parameters"]]
        assert store.covariance(7) is None  # v1 writer stored none
        sp = noisy_spectra(np.random.default_rng(2), {"theta02": (1.0, 0.3)}, 0.01)
        sid = store.record_session(model, taken_at=T0, result_record=rec, spectra=sp)
        assert [x.id for x in store.sessions(model)] == [7, sid]
        t, value, _std = store.parameter_history(model, "a1")
        assert len(t) == 2 and value[0] == value[1] == std_free(rec, "a1", "estimate")
        assert store.integrity_check() == "ok"


# -- safety: concurrent writers, a killed writer ---------------------------------------


def _writer(path: str, worker: int, rec: dict, robot: RobotInfo, barrier) -> None:
    try:
        store = open_store(path)  # the store may not exist yet: created concurrently
    except BaseException:
        barrier.abort()  # the others fail too instead of waiting for this one forever
        raise
    barrier.wait(60)
    for j in range(10):
        taken = T0 + timedelta(minutes=10 * worker + j)
        store.record_session(robot, taken_at=taken, result_record=rec, label=f"w{worker}.{j}")
        time.sleep(0.003)  # some work between writes, so that the writers interleave
    store.close()


def test_concurrent_writers(tmp_path, a4):
    model, rec = a4
    path = str(tmp_path / "shared.sqlite")
    # fork where available (no store is open in this process); spawn elsewhere
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    barrier = ctx.Barrier(4)
    procs = [
        ctx.Process(target=_writer, args=(path, w, rec, RobotInfo.from_model(model), barrier))
        for w in range(4)
    ]
    for p in procs:
        p.start()
    try:
        for p in procs:
            p.join(60)
    finally:
        for p in procs:
            p.kill()  # a stuck writer must not hang the test run at exit
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    with open_store(path) as store:
        sessions = store.sessions("GE A4")
        assert len(sessions) == 40 and len({s.id for s in sessions}) == 40
        assert sorted(s.label for s in sessions) == sorted(
            f"w{w}.{j}" for w in range(4) for j in range(10)
        )
        for s in sessions:
            assert store.result_record(s.id) == rec and len(store.estimates(s.id)) == 38
        assert store.integrity_check() == "ok"


def _connect_with(monkeypatch, hook):
    """Make the next ``sqlite3.connect`` return a connection that calls ``hook(sql)`` first."""
    real = sqlite3.connect

    class Hooked(sqlite3.Connection):
        def execute(self, sql, *args):
            hook(sql)
            return super().execute(sql, *args)

    def connect(*args, **kw):
        monkeypatch.setattr(sqlite3, "connect", real)  # only the first connection is hooked
        return real(*args, factory=Hooked, **kw)

    monkeypatch.setattr(sqlite3, "connect", connect)


def test_a_store_created_while_it_is_being_opened_is_not_foreign(tmp_path, monkeypatch):
    """Another process creates the store between this opener's reads of id and tables.

    The opener reads the application id, the version and the table count in one read
    transaction, so it sees the file before or after the other's first migration, never
    half of each (it would call a fresh store "not a calbench history store").
    """
    path = tmp_path / "new.sqlite"
    other: dict = {}

    def open_and_close():
        with open_store(path, timeout_s=30) as s:
            other["version"] = s.version

    def create_meanwhile(sql):
        if sql.startswith("SELECT count(*) FROM sqlite_schema") and not other:
            other["thread"] = t = threading.Thread(target=open_and_close)
            t.start()
            t.join(1.0)  # done at once when nothing holds it up

    _connect_with(monkeypatch, create_meanwhile)
    with open_store(path) as store:
        assert store.version == SCHEMA_VERSION
    other["thread"].join(30)
    assert other["version"] == SCHEMA_VERSION


def test_open_retries_the_switch_to_wal_while_another_opener_holds_the_lock(tmp_path, monkeypatch):
    """Two openers switching a new file to WAL at once: SQLite refuses one without waiting."""
    refusals = []

    def busy(sql):
        if sql == "PRAGMA journal_mode = WAL" and len(refusals) < 3:
            refusals.append(sql)
            raise sqlite3.OperationalError("database is locked")

    _connect_with(monkeypatch, busy)
    with open_store(tmp_path / "h.sqlite") as store:
        assert store.version == SCHEMA_VERSION and len(refusals) == 3
    _connect_with(monkeypatch, busy)
    refusals.clear()
    with pytest.raises(sqlite3.OperationalError, match="locked"):
        open_store(tmp_path / "g.sqlite", timeout_s=0.0)  # no time to wait: the error


CRASH_SCRIPT = """
import json, pathlib, sys, time
from calib.history import open_store
from calib.io import read_model
store = open_store(sys.argv[1])
rec = json.loads(pathlib.Path(sys.argv[3]).read_text())
def hold():  # inside the transaction, everything written, before COMMIT
    pathlib.Path(sys.argv[2]).write_text("writing")
    time.sleep(120)
store._before_commit = hold
store.record_session(read_model(sys.argv[4]), taken_at="2026-04-01T00:00:00Z",
                     result_record=rec, label="killed")
"""


def test_killed_writer_leaves_the_store_intact(tmp_path, a4):
    model, rec = a4
    path = tmp_path / "h.sqlite"
    with open_store(path) as store:
        for d in range(3):
            store.record_session(model, taken_at=T0 + timedelta(days=d), result_record=rec)
    marker, rec_file = tmp_path / "marker", tmp_path / "rec.json"
    rec_file.write_text(json.dumps(rec))
    args = [str(path), str(marker), str(rec_file), str(EXAMPLE / "model.toml")]
    proc = subprocess.Popen(
        [sys.executable, "-c", CRASH_SCRIPT, *args], env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    try:
        deadline = time.monotonic() + 30
        while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert marker.exists(), "the writer did not reach its transaction"
        with open_store(path) as reader:  # WAL: readers are not blocked by the writer
            assert len(reader.sessions("GE A4")) == 3
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    with open_store(path, timeout_s=5) as store:
        assert store.integrity_check() == "ok"
        sessions = store.sessions("GE A4")
        assert [s.taken_at for s in sessions] == [T0 + timedelta(days=d) for d in range(3)]
        assert all(store.result_record(s.id) == rec for s in sessions)
        n_rows = store._conn.execute("SELECT count(*) FROM estimates").fetchone()[0]
        assert n_rows == 3 * 38  # nothing of the killed session
        store.record_session(model, taken_at="2026-04-01T00:00:00Z", result_record=rec)
        assert len(store.sessions("GE A4")) == 4


# -- change detection ------------------------------------------------------------------


def test_static_changes_flag_the_shifted_parameter_only(tmp_path, a4):
    model, rec = a4
    n_par = len(model.parameter_names)
    rng = np.random.default_rng(20260302)
    values = rng.normal(size=(12, n_par))
    shifted = model.parameter_names.index("b2")
    values[10:, shifted] += 6.0  # sessions 11 and 12: a 6-std step in b2
    store = open_store(tmp_path / "h.sqlite")
    ids = []
    for i in range(12):
        r = synthetic_record(rec, values[i], np.ones(n_par))
        ids.append(store.record_session(model, taken_at=T0 + timedelta(days=i), result_record=r))

    healthy = [f for f in store.flag_changes(model) if f.session_id in ids[:10]]
    assert healthy == []
    # the healthy sessions 2..10 are tested, not skipped: at a loose rate some of them flag
    loose = {f.session_id for f in store.flag_changes(model, alpha=0.5)}
    assert ids[0] not in loose and loose & set(ids[1:10])
    flags = store.flag_changes(model, baseline=10, alpha=0.01)
    assert [(f.session_id, f.parameter, f.kind) for f in flags] == [
        (ids[10], "b2", "static"),
        (ids[11], "b2", "static"),
    ]
    c = static_threshold(n_par, 0.01)
    for f in flags:
        assert f.threshold == pytest.approx(c) and f.z > c and f.freq_hz is None
        assert f.delta == pytest.approx(6.0, abs=3 * f.std) and f.unit == "in"
        assert f.z == pytest.approx(f.delta / f.std)
        assert "static b2 changed by +" in f.describe()
    # baseline "first": no false flag anywhere; the step may be missed (z ~ 6 / sqrt(2))
    assert {f.parameter for f in store.flag_changes(model, baseline="first")} <= {"b2"}

    png = plot_trends(store, "GE A4", ["a1", "b2"], tmp_path / "trend.png", flags=flags)
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".trend")]
    for bad in ("last", 0, True):
        with pytest.raises(CalibInputError, match="baseline"):
            store.flag_changes(model, baseline=bad)
    with pytest.raises(CalibInputError, match="alpha"):
        store.flag_changes(model, alpha=1.5)
    store.close()


@pytest.mark.parametrize("baseline", [1, 4])
def test_false_alarm_rate_of_healthy_histories(baseline):
    alpha, n_hist, n_sess, n_par = 0.01, 200, 12, 38
    rng = np.random.default_rng(7 + baseline)
    alarms = 0
    for _ in range(n_hist):
        std = rng.uniform(0.5, 2.0, size=n_par)  # stated stds differ by parameter
        values = rng.normal(size=(n_sess, n_par)) * std
        z, _d, _s = change_z(values, np.broadcast_to(std, values.shape), baseline=baseline)
        c = static_threshold(n_par, alpha)
        alarms += int(np.sum(np.any(np.abs(z) > c, axis=1)))
    n = n_hist * (n_sess - baseline)
    assert alarms / n <= alpha + 3 * math.sqrt(alpha * (1 - alpha) / n)
    assert alarms > 0  # the test does raise alarms at about its stated rate


def test_false_alarm_rate_of_healthy_spectra():
    alpha, n_hist, n_sess, n_par, n_freq = 0.01, 200, 8, 3, 64
    rng = np.random.default_rng(11)
    sigma = 0.05
    alarms = 0
    for _ in range(n_hist):
        noise = rng.normal(size=(2, n_sess, n_par, n_freq)) * sigma / math.sqrt(2)
        x = 1.0 + noise[0] + 1j * noise[1]
        z = np.stack(  # one call per parameter spectrum, as flag_changes does
            [
                change_z(x[:, p], np.full(x[:, p].shape, sigma), baseline=2, pool_scatter=True)[0]
                for p in range(n_par)
            ],
            axis=1,
        )
        alarms += int(np.sum(np.any(z > spectrum_threshold(n_par * n_freq, alpha), axis=(1, 2))))
    n = n_hist * (n_sess - 2)
    assert alarms / n <= alpha + 3 * math.sqrt(alpha * (1 - alpha) / n)


def test_thresholds():
    assert static_threshold(1, 0.05) == pytest.approx(1.959964, abs=1e-6)
    assert static_threshold(38, 0.01) == pytest.approx(3.6491, abs=1e-4)
    c = spectrum_threshold(100, 0.01)
    assert math.exp(-(c**2)) * 100 == pytest.approx(0.01)


def test_resonance_drop_flagged_at_its_frequency(tmp_path, a4):
    model, _rec = a4
    rng = np.random.default_rng(5)
    gains = {"theta02": (1.0, 0.4), "beta2": (0.3, 0.6), "k2": (0.5, 0.5)}
    store = open_store(tmp_path / "h.sqlite")
    ids = []
    for i in range(8):
        g = dict(gains)
        if i >= 6:
            g["beta2"] = (0.3, 0.6 * 0.7)  # the 12.5 Hz resonance of beta2 drops by 30 %
        sp = noisy_spectra(rng, g, std=0.3)  # the peaks are 10 to 25 in deg/N
        ids.append(store.record_session(model, taken_at=T0 + timedelta(days=i), spectra=sp))
    flags = store.flag_changes(model, baseline=3)
    assert [(f.session_id, f.parameter, f.kind) for f in flags] == [
        (ids[6], "beta2", "spectrum"),
        (ids[7], "beta2", "spectrum"),
    ]
    half_power_hz = ZETA * MODES_HZ[1]
    for f in flags:
        assert abs(f.freq_hz - MODES_HZ[1]) <= half_power_hz
        assert f.threshold == pytest.approx(spectrum_threshold(3 * FREQ_HZ.size, 0.01))
        assert f.z > f.threshold and isinstance(f.delta, complex)
        peak = resonances((0.0, 0.6 * 0.3))[np.argmin(abs(FREQ_HZ - f.freq_hz))]
        assert abs(f.delta + peak) <= 4 * f.std  # the change is minus 30 % of the mode
    assert store.flag_changes(model, baseline=6) != []
    assert [f for f in store.flag_changes(model, baseline=3) if f.session_id in ids[:6]] == []
    # the healthy sessions after the baseline (ids[3:6]) are tested: at a loose rate they flag
    loose = {f.session_id for f in store.flag_changes(model, baseline=3, alpha=0.9)}
    assert loose.isdisjoint(ids[:3]) and loose & set(ids[3:6])
    store.close()


# -- the baseline scatter (Birge ratio) ------------------------------------------------


def test_change_z_against_a_hand_computation():
    """Weighted baseline mean, Birge ratio R^2 = chi2 / (k - 1), its floor at 1, exclusions."""
    nan = np.nan
    # columns: unequal weights that scatter; scatter below the stds; an unusable baseline
    # entry; a session entry with no std (not tested)
    values = np.array([[1.0, 1.0, 100.0, 0.0], [4.0, 1.1, 2.0, 0.0], [5.0, 3.05, 4.0, 9.0]])
    std = np.array([[1.0, 1.0, nan, 1.0], [2.0, 1.0, 1.0, 1.0], [0.5, 1.0, 1.0, 0.0]])
    z, delta, sigma = change_z(values, std, baseline=2)
    assert z.shape == delta.shape == sigma.shape == (1, 4)
    # column 0: w = (1, 1/4), m = (1 + 1) / 1.25 = 1.6, chi2 = 0.6^2 + 2.4^2 / 4 = 1.8 = R^2,
    # v = R^2 / sum(w) = 1.44, sigma = sqrt(0.5^2 + 1.44) = 1.3, z = 3.4 / 1.3
    assert delta[0, 0] == pytest.approx(3.4, rel=1e-12)
    assert sigma[0, 0] == pytest.approx(1.3, rel=1e-12)
    assert z[0, 0] == pytest.approx(3.4 / 1.3, rel=1e-12)  # 1.05**-0.5 * 3.4 without scatter
    # column 1: R^2 = 0.005 < 1 counts as 1: v = 1 / 2, z = 2 / sqrt(1.5)
    assert z[0, 1] == pytest.approx(2.0 / math.sqrt(1.5), rel=1e-12)
    # column 2: the NaN-std baseline entry is out: m = 2, no dof, v = 1, z = 2 / sqrt(2)
    assert z[0, 2] == pytest.approx(math.sqrt(2.0), rel=1e-12)
    assert np.isnan(z[0, 3])  # std 0 in the session: not tested


def test_pooled_scatter_of_a_spectrum_against_a_hand_computation():
    """One Birge ratio over the lines of a spectrum: sum(chi2) / sum(dof)."""
    values = np.array([[0.0, 1j], [4.0, 1j], [5.0, 3.0 + 1j]])  # 2 baseline sessions, 2 lines
    std = np.ones(values.shape)
    z, delta, sigma = change_z(values, std, baseline=2, pool_scatter=True)
    # line 0: m = 2, chi2 = 8; line 1: m = 1j, chi2 = 0; pooled R^2 = 8 / 2 = 4, v = 4 / 2 = 2
    assert np.allclose(delta, [[3.0, 3.0]], rtol=0, atol=1e-12)
    assert np.allclose(sigma, [[math.sqrt(3.0)] * 2], rtol=1e-12, atol=0)
    assert np.allclose(z, [[math.sqrt(3.0)] * 2], rtol=1e-12, atol=0)
    # per line (not pooled) the ratios are 8 and 1 (floor): v = 4 and 0.5
    z_line, _d, _s = change_z(values, std, baseline=2)
    assert np.allclose(z_line, [[3 / math.sqrt(5.0), 3 / math.sqrt(1.5)]], rtol=1e-12, atol=0)


def test_baseline_scatter_decides_the_flag(tmp_path, a4):
    """A scattered baseline of b2 (0, 3, -3, 0 with stds 1) widens its sigma to sqrt(2.5).

    Then a later b2 of 5 has z = 5 / sqrt(2.5) = 3.16, below the Bonferroni threshold
    3.649 for 38 parameters (without the scatter term z = 5 / sqrt(1.25) = 4.47 would
    flag it), and a b2 of 7 has z = 4.43 and is flagged.
    """
    model, rec = a4
    n_par = len(model.parameter_names)
    j = model.parameter_names.index("b2")
    b2 = [0.0, 3.0, -3.0, 0.0, 5.0, 7.0]
    store = open_store(tmp_path / "h.sqlite")
    ids = []
    for i, b in enumerate(b2):
        values = np.zeros(n_par)
        values[j] = b
        r = synthetic_record(rec, values, np.ones(n_par))
        ids.append(store.record_session(model, taken_at=T0 + timedelta(days=i), result_record=r))
    c = static_threshold(n_par, 0.01)
    assert 5 / math.sqrt(2.5) < c < 5 / math.sqrt(1.25)
    flags = store.flag_changes(model, baseline=4)
    assert [(f.session_id, f.parameter) for f in flags] == [(ids[5], "b2")]
    (f,) = flags
    assert f.std == pytest.approx(math.sqrt(2.5), rel=1e-12)
    assert f.z == pytest.approx(7 / math.sqrt(2.5), rel=1e-12) and f.threshold == pytest.approx(c)
    store.close()


# -- the trend plot: no side effects, the atomic writer ----------------------------------


NO_SIDE_EFFECTS_SCRIPT = """
import sys
import calib.history
assert "matplotlib" not in sys.modules, "import calib.history loaded matplotlib"
import matplotlib
matplotlib.use("svg")
from calib.history import open_store, plot_trends
from calib.io import read_model
model = read_model(sys.argv[2])
store = open_store(sys.argv[1])
plot_trends(store, model.name, ["a1"], sys.argv[3])
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
print("ok")
"""


def test_plot_leaves_matplotlib_alone_and_writes_atomically(tmp_path, a4):
    model, rec = a4
    db = tmp_path / "h.sqlite"
    with open_store(db) as store:
        for d in range(2):
            store.record_session(model, taken_at=T0 + timedelta(days=d), result_record=rec)
    png = tmp_path / "trend.png"
    png.write_bytes(b"old")
    png.chmod(0o640)  # an existing target keeps its mode (the atomic writer's contract)
    old_inode = png.stat().st_ino
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [str(db), str(EXAMPLE / "model.toml"), str(png)]
    proc = subprocess.run(
        [sys.executable, "-c", NO_SIDE_EFFECTS_SCRIPT, *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0 and proc.stdout == "ok\n", proc.stderr[-2000:]
    assert png.read_bytes()[:8] == PNG_SIGNATURE  # the format of the target's suffix
    assert png.stat().st_mode & 0o777 == 0o640
    assert png.stat().st_ino != old_inode  # a new file renamed into place, not overwritten
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


# -- calbench history ------------------------------------------------------------------


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    rc = calbench(["history", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_input_error(result, match: str) -> None:
    rc, _out, err = result
    assert rc == 2
    assert err.startswith("calbench: error: ") and err.count("\n") == 1, err
    assert match in err, err


def test_commands(tmp_path, a4, capsys):
    _model, rec = a4
    db, res = tmp_path / "h.sqlite", tmp_path / "R.json"
    res.write_text(json.dumps(rec))
    toml = EXAMPLE / "model.toml"
    for d in range(3):
        at = (T0 + timedelta(days=d)).isoformat()
        rc, out, _err = run_cli(capsys, "record", db, toml, "--taken-at", at, "--result", res)
        assert (rc, out) == (0, f"session {d + 1}\n")
    assert_input_error(
        run_cli(capsys, "record", db, toml, "--taken-at", T0.isoformat(), "--result", res),
        "already has a session",
    )
    rc, out, _err = run_cli(capsys, "list", db, "GE A4")
    lines = out.splitlines()
    assert rc == 0 and len(lines) == 3
    assert lines[0].split("\t") == ["1", "2026-03-02T07:15:00.000000Z", "", "static"]
    assert run_cli(capsys, "flag", db, "GE A4")[:2] == (0, "")  # identical sessions: no change
    rc, _out, _err = run_cli(capsys, "plot", db, "GE A4", "a1", "k1", "--out", tmp_path / "t.png")
    assert rc == 0 and (tmp_path / "t.png").read_bytes()[:8] == PNG_SIGNATURE
    assert_input_error(run_cli(capsys, "list", tmp_path / "none.sqlite", "GE A4"), "no such store")
    assert_input_error(run_cli(capsys, "list", db, "KUKA"), "robot 'KUKA' is not in the store")
    assert_input_error(run_cli(capsys, "flag", db, "GE A4", "--baseline", "x"), "--baseline")
    assert_input_error(run_cli(capsys, "flag", db, "GE A4", "--baseline", "0"), "baseline")
    assert_input_error(run_cli(capsys, "flag", db, "GE A4", "--alpha", "2"), "alpha")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    at = (T0 + timedelta(days=9)).isoformat()
    assert_input_error(
        run_cli(capsys, "record", db, toml, "--taken-at", at, "--result", bad), "bad.json"
    )
    assert_input_error(
        run_cli(capsys, "record", db, toml, "--taken-at", at, "--result", tmp_path / "no.json"),
        "no.json",
    )
    assert [ln.split("\t")[0] for ln in run_cli(capsys, "list", db, "GE A4")[1].splitlines()] == [
        "1",
        "2",
        "3",
    ]  # nothing of the refused records


def test_flag_command_exits_1_with_the_flags(tmp_path, a4, capsys):
    model, rec = a4
    n_par = len(model.parameter_names)
    j = model.parameter_names.index("b2")
    db, toml = tmp_path / "h.sqlite", EXAMPLE / "model.toml"
    for d, b2 in enumerate([0.0, 0.0, 0.0, 9.0]):
        values = np.zeros(n_par)
        values[j] = b2
        res = tmp_path / f"R{d}.json"
        res.write_text(json.dumps(synthetic_record(rec, values, np.ones(n_par))))
        at = (T0 + timedelta(days=d)).isoformat()
        assert run_cli(capsys, "record", db, toml, "--taken-at", at, "--result", res)[0] == 0
    rc, out, err = run_cli(capsys, "flag", db, "GE A4", "--baseline", "3", "--alpha", "0.05")
    assert (rc, err) == (1, "")
    (line,) = out.splitlines()
    z = 9 / math.sqrt(1 + 1 / 3)
    assert line.startswith("2026-03-05T07:15:00.000000Z session 4: static b2 changed by +9 in")
    assert f"z {z:.2f}, threshold {static_threshold(n_par, 0.05):.2f})" in line
    # the console script's exit status is the command's
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "bench", "history", "flag", str(db), "GE A4", "--baseline", "3"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 1 and "static b2 changed by +9" in proc.stdout, proc.stderr


def test_record_command_with_spectra_and_settings(tmp_path, capsys):
    rng = np.random.default_rng(3)
    db, toml = tmp_path / "h.sqlite", EXAMPLE / "model.toml"
    spectra = noisy_spectra(rng, {"a2": (1.0, 0.5), "b2": (0.2, 0.4)}, 0.05)
    npz = tmp_path / "spectra.npz"
    arrays = {"freq_hz": FREQ_HZ}
    for sp in spectra:
        arrays[f"value:{sp.name}"] = sp.value
        arrays[f"std:{sp.name}"] = sp.std
    np.savez(npz, **arrays)
    settings = tmp_path / "settings.json"
    settings.write_text(json.dumps({"shaker": "B&K 4809", "level_n": 2.5}))
    argv = ["record", db, toml, "--taken-at", "2026-03-02T07:15:00Z", "--spectra", npz]
    rc, out, _err = run_cli(capsys, *argv, "--settings", settings, "--label", "month 1")
    assert (rc, out) == (0, "session 1\n")
    rc, out, _err = run_cli(capsys, "list", db, "GE A4")
    assert out == "1\t2026-03-02T07:15:00.000000Z\tmonth 1\ta2 b2\n"
    with open_store(db) as store:
        (s,) = store.sessions("GE A4")
        assert s.settings == {"shaker": "B&K 4809", "level_n": 2.5} and not s.has_static
        got = store.spectra(s.id)
        assert_stored_at_measurement_precision(got["b2"], spectra[1])
        assert got["b2"].unit == ""
    np.savez(tmp_path / "broken.npz", freq_hz=FREQ_HZ, **{"value:a2": spectra[0].value})
    argv = ["record", db, toml, "--taken-at", "2026-03-03T07:15:00Z"]
    assert_input_error(
        run_cli(capsys, *argv, "--spectra", tmp_path / "broken.npz"), "no array 'std:a2'"
    )
