"""``calbench history`` on hostile stores: damaged, a directory, locked, empty, bad input.

Each case: exit status 2, one line ``calbench: error: ...`` naming the store or
the input, no traceback, and no store created or changed.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from bench.cli.history import DEFAULT_WAIT_S
from bench.cli.main import main as calbench
from calib.history import ParameterSpectrum, StoreLockedError, open_store
from calib.io import read_measurements, read_model
from calib.static.identify import identify
from calib.static.results import result_record

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "bench" / "examples" / "a4"
MODEL = EXAMPLE / "model.toml"
T0 = datetime(2026, 3, 2, 7, 15, tzinfo=UTC)
FREQ_HZ = np.arange(2.0, 30.0 + 1e-9, 0.25)


@pytest.fixture(scope="module")
def record_file(tmp_path_factory):
    """RESULT.json of the A4 example's identification."""
    model = read_model(MODEL)
    rec = result_record(identify(model, read_measurements(EXAMPLE / "data.csv", model)))
    path = tmp_path_factory.mktemp("rec") / "RESULT.json"
    path.write_text(json.dumps(rec))
    return path


def run(capsys, *argv) -> tuple[int, str, str]:
    rc = calbench(["history", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(result, *fragments: str) -> str:
    rc, _out, err = result
    assert rc == 2, err
    assert err.startswith("calbench: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, err
    return err


def files_of(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def make_store(path: Path, record_file: Path, n: int = 3) -> None:
    """A store with ``n`` sessions, each with a static record and two spectra."""
    model = read_model(MODEL)
    rec = json.loads(record_file.read_text())
    rng = np.random.default_rng(4)
    with open_store(path) as store:
        for d in range(n):
            spectra = [
                ParameterSpectrum(
                    name,
                    FREQ_HZ,
                    rng.normal(size=FREQ_HZ.size) + 1j * rng.normal(size=FREQ_HZ.size),
                    np.full(FREQ_HZ.size, 0.1),
                    "in/N",
                )
                for name in ("a2", "b2")
            ]
            store.record_session(
                model, taken_at=T0 + timedelta(days=d), result_record=rec, spectra=spectra
            )


def corrupt_page(path: Path, page: int) -> None:
    """Overwrite one page (1-based) of an SQLite file with seeded garbage."""
    con = sqlite3.connect(path)
    size = con.execute("PRAGMA page_size").fetchone()[0]
    con.close()
    with open(path, "r+b") as f:
        f.seek((page - 1) * size)
        f.write(np.random.default_rng(page).bytes(size))


def root_page(path: Path, table: str) -> int:
    con = sqlite3.connect(path)
    page = con.execute("SELECT rootpage FROM sqlite_schema WHERE name = ?", (table,)).fetchone()
    con.close()
    return int(page[0])


# -- a damaged store -------------------------------------------------------------------


@pytest.mark.parametrize("table", ["spectra", "sessions", "raw_files"])
def test_a_store_with_one_corrupted_page_is_a_one_line_error(tmp_path, capsys, record_file, table):
    """A command that meets the damaged page fails with one line; ``record`` checks first.

    A reading command that does not need the page (``list`` and ``plot`` do not read the
    spectra's table; ``plot`` reads the sessions through their index; none reads
    ``raw_files``) answers from the intact pages, exactly as before the damage. ``record``
    refuses a store with any damaged page, even one its own writes would not touch.
    """
    db = tmp_path / "h.sqlite"
    make_store(db, record_file)
    intact = {cmd: run(capsys, cmd, db, "GE A4")[:2] for cmd in ("list", "flag")}
    corrupt_page(db, root_page(db, table))
    before = files_of(tmp_path)
    at = (T0 + timedelta(days=9)).isoformat()
    must_fail = {
        "spectra": {"flag", "record"},
        "sessions": {"list", "flag", "record"},
        "raw_files": {"record"},
    }[table]
    for argv in (
        ("list", db, "GE A4"),
        ("flag", db, "GE A4"),
        ("plot", db, "GE A4", "a1", "--out", tmp_path / "t.png"),
        ("record", db, MODEL, "--taken-at", at, "--result", record_file),
    ):
        result = run(capsys, *argv)
        if argv[0] in must_fail:
            assert_one_line_error(result, str(db), "store is damaged")
        elif argv[0] in intact:
            assert result[:2] == intact[argv[0]] and result[2] == ""
        else:
            assert result == (0, "", "")
            (tmp_path / "t.png").unlink()
        assert files_of(tmp_path) == before  # nothing changed, nothing left behind


def test_a_store_with_a_corrupted_header_is_not_a_store(tmp_path, capsys, record_file):
    db = tmp_path / "h.sqlite"
    make_store(db, record_file)
    corrupt_page(db, 1)
    before = files_of(tmp_path)
    assert_one_line_error(run(capsys, "list", db, "GE A4"), str(db), "not a usable SQLite store")
    assert files_of(tmp_path) == before


# -- a directory, an empty file, a missing store ----------------------------------------


def test_a_directory_given_as_the_store(tmp_path, capsys, record_file):
    folder = tmp_path / "reports"
    folder.mkdir()
    at = T0.isoformat()
    for argv in (
        ("list", folder, "GE A4"),
        ("flag", folder, "GE A4"),
        ("plot", folder, "GE A4", "a1", "--out", tmp_path / "t.png"),
        ("record", folder, MODEL, "--taken-at", at, "--result", record_file),
    ):
        assert_one_line_error(run(capsys, *argv), str(folder), "is a directory")
    assert list(folder.iterdir()) == [] and not (tmp_path / "t.png").exists()


def test_reading_commands_never_write_a_schema_into_an_empty_file(tmp_path, capsys):
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    for argv in (
        ("list", empty, "GE A4"),
        ("flag", empty, "GE A4"),
        ("plot", empty, "GE A4", "a1", "--out", tmp_path / "t.png"),
    ):
        assert_one_line_error(run(capsys, *argv), str(empty), "empty file")
        assert empty.stat().st_size == 0
        assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.sqlite"]  # no -wal, -shm
    missing = tmp_path / "missing.sqlite"
    assert_one_line_error(run(capsys, "list", missing, "GE A4"), "no such store")
    assert not missing.exists()


def test_record_with_bad_input_creates_no_store(tmp_path, capsys, record_file):
    db = tmp_path / "new.sqlite"
    bad_model = tmp_path / "model.toml"
    bad_model.write_text('format = "calbench-model/1"\nname = "X"\njoints = "RQ"\n')
    wrong = json.loads(record_file.read_text())
    wrong["units"]["length"] = "mm"
    wrong_file = tmp_path / "wrong.json"
    wrong_file.write_text(json.dumps(wrong))
    npz = tmp_path / "broken.npz"
    np.savez(npz, freq_hz=FREQ_HZ)
    np.savez(tmp_path / "nostd.npz", freq_hz=FREQ_HZ, **{"value:a2": FREQ_HZ + 0j})
    at = ("--taken-at", T0.isoformat())
    cases = [
        ((db, bad_model, *at, "--result", record_file), str(bad_model)),
        ((db, MODEL, *at, "--result", wrong_file), "length unit 'mm' in the record"),
        ((db, MODEL, *at, "--result", tmp_path / "none.json"), "none.json"),
        ((db, MODEL, "--taken-at", "yesterday", "--result", record_file), "ISO-8601"),
        ((db, MODEL, *at), "needs a result_record or spectra"),
        ((db, MODEL, *at, "--spectra", tmp_path / "nostd.npz"), "no array 'std:a2'"),
        ((db, MODEL, *at, "--result", record_file, "--raw-file", tmp_path), "not a file"),
    ]
    for argv, fragment in cases:
        assert_one_line_error(run(capsys, "record", *argv), fragment)
        assert not db.exists(), argv
        assert not list(tmp_path.glob("new.sqlite*"))
    # the same command with good input creates the store
    assert run(capsys, "record", db, MODEL, *at, "--result", record_file)[:2] == (0, "session 1\n")


def test_raw_files_are_referenced_by_content(tmp_path, capsys, record_file):
    db = tmp_path / "h.sqlite"
    raw = tmp_path / "posture-05.npz"
    np.savez(raw, H=np.random.default_rng(1).normal(size=250_000))  # 2 MB of FRF-like data
    at = ("--taken-at", T0.isoformat())
    assert run(capsys, "record", db, MODEL, *at, "--result", record_file, "--raw-file", raw)[0] == 0
    with open_store(db) as store:
        (s,) = store.sessions("GE A4")
        (ref,) = store.raw_files(s.id)
        assert (ref.name, ref.bytes, ref.path) == ("posture-05.npz", raw.stat().st_size, str(raw))
        assert ref.matches() and ref.matches(raw)
    assert db.stat().st_size < raw.stat().st_size / 10  # referenced, not copied
    data = bytearray(raw.read_bytes())
    data[len(data) // 2] ^= 1
    raw.write_bytes(bytes(data))  # one bit of the file changed since
    assert not ref.matches()


# -- a locked store ----------------------------------------------------------------------


def _hold(path: Path, sql: tuple[str, ...], seconds: float, started: threading.Event):
    con = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
    for s in sql:
        con.execute(s)
    started.set()
    time.sleep(seconds)
    con.execute("COMMIT")
    con.close()


def _locked(path: Path, sql: tuple[str, ...], seconds: float) -> threading.Thread:
    started = threading.Event()
    t = threading.Thread(target=_hold, args=(path, sql, seconds, started))
    t.start()
    assert started.wait(30)
    return t


WRITER = ("BEGIN IMMEDIATE",)  # another writer's transaction
EXCLUSIVE = ("PRAGMA locking_mode = EXCLUSIVE", "BEGIN EXCLUSIVE")  # readers locked out too


def test_a_locked_store_waits_then_fails_with_one_line(tmp_path, capsys, record_file):
    db = tmp_path / "h.sqlite"
    make_store(db, record_file, n=1)
    at = (T0 + timedelta(days=5)).isoformat()
    record = ("record", db, MODEL, "--taken-at", at, "--result", record_file)
    for argv, lock in (
        ((*record, "--wait", "0.5"), WRITER),
        (("list", db, "GE A4", "--wait", "0.5"), EXCLUSIVE),
    ):
        holder = _locked(db, lock, 2.0)
        t0 = time.monotonic()
        err = assert_one_line_error(
            run(capsys, *argv), str(db), "locked", "waiting 0.5 s", "--wait"
        )
        waited = time.monotonic() - t0
        holder.join()
        assert 0.5 <= waited < 1.9, (waited, err)  # it waited as long as asked, not longer
    with open_store(db) as store:
        assert len(store.sessions("GE A4")) == 1  # nothing of the refused record


def test_a_lock_released_within_the_wait_lets_the_command_through(tmp_path, capsys, record_file):
    db = tmp_path / "h.sqlite"
    make_store(db, record_file, n=1)
    holder = _locked(db, WRITER, 0.5)
    at = (T0 + timedelta(days=5)).isoformat()
    rc, out, err = run(capsys, "record", db, MODEL, "--taken-at", at, "--result", record_file)
    holder.join()
    assert (rc, out, err) == (0, "session 2\n", "")


def test_the_wait_is_documented_and_checked(capsys):
    assert DEFAULT_WAIT_S == 60.0
    assert calbench(["history", "list", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--wait SECONDS" in text and "(default 60)" in text
    for bad in ("-1", "nan", "inf", "x"):
        assert calbench(["history", "list", "h.sqlite", "GE A4", "--wait", bad]) == 2
        assert "--wait: expected seconds >= 0" in capsys.readouterr().err


def test_the_lock_error_is_still_an_sqlite_operational_error(tmp_path, record_file):
    db = tmp_path / "h.sqlite"
    make_store(db, record_file, n=1)
    holder = _locked(db, WRITER, 0.8)
    try:
        with open_store(db, timeout_s=0.2) as store, pytest.raises(StoreLockedError) as e:
            store.record_session(
                read_model(MODEL),
                taken_at=T0 + timedelta(days=3),
                result_record=json.loads(record_file.read_text()),
            )
        assert isinstance(e.value, sqlite3.OperationalError)
        assert str(e.value).startswith(f"{db}: store is locked")
    finally:
        holder.join()
    assert os.path.getsize(db) > 0
