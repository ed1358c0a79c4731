"""UFF dataset 58 (calib.frf.uff58): round trip, standard header columns, bad input, atomicity."""

from __future__ import annotations

import os
from datetime import datetime

import numpy as np
import pytest

from calib.frf.uff58 import read_uff58, read_uff58_records, write_uff58

FREQ = np.arange(2.0, 120.0 + 1e-9, 0.125)  # [Hz], 945 lines
NODES = [101, 7, 2024]
DIRS = ["+X", -2, "Z"]


@pytest.fixture(scope="module")
def frf() -> np.ndarray:
    rng = np.random.default_rng(58)
    mag = 10.0 ** rng.uniform(-9, 9, (3, FREQ.size))
    return mag * (rng.standard_normal((3, FREQ.size)) + 1j * rng.standard_normal((3, FREQ.size)))


def _write(path, H, **kw):
    args = dict(node_ids=NODES, directions=DIRS, ref_node=101, ref_direction="+X")
    args.update(kw)
    write_uff58(path, FREQ, H, **args)


def test_round_trip(tmp_path, frf):
    path = tmp_path / "frf.uff"
    _write(path, frf, created=datetime(2024, 3, 5, 14, 7, 9))
    d = read_uff58(path)
    assert d.H.shape == frf.shape and np.iscomplexobj(d.H)
    for part in (np.real, np.imag):
        rel = np.abs(part(d.H) - part(frf)) / np.abs(part(frf))
        assert rel.max() < 1e-12  # 13 significant digits: <= 5e-13
    np.testing.assert_array_equal(d.freq_hz, FREQ)
    np.testing.assert_array_equal(d.node_ids, NODES)
    np.testing.assert_array_equal(d.directions, [1, -2, 3])
    assert (d.ref_node, d.ref_direction) == (101, 1)
    assert d.function_type == 4 and d.ordinate == "acceleration/force"
    assert d.units == ("m/s^2", "N")
    rec = d.records[1]
    assert rec.id_lines[0] == "FRF 7:-Y/101:+X"
    assert rec.id_lines[2] == "05-MAR-24 14:07:09"
    assert rec.function_name == "FRF" and rec.function_id == 2 and rec.load_case == 0
    assert rec.response_entity == "NONE" and rec.even and rec.ordinate_type == 6


def test_real_data_and_inexact_abscissa(tmp_path):
    freq = np.arange(1, 2001) * 1000.0 / 3001.0  # increment not exact in 6 digits
    H = np.random.default_rng(1).standard_normal((2, freq.size))
    path = tmp_path / "real.uff"
    write_uff58(
        path,
        freq,
        H,
        node_ids=[1, 2],
        directions=[3, 3],
        ref_node=9,
        ref_direction=-3,
        ordinate="velocity/force",
        units=("mm/s", "kN"),
    )
    d = read_uff58(path)
    assert not np.iscomplexobj(d.H) and d.records[0].ordinate_type == 4
    np.testing.assert_allclose(d.H, H, rtol=1e-12)
    np.testing.assert_allclose(d.freq_hz, freq, rtol=1e-14)  # ID line 5 keeps them exact
    assert d.ordinate == "velocity/force" and d.units == ("mm/s", "kN")
    # without the calbench ID line 5, the 6 digits of record 7 are all there is
    text = path.read_text().replace("calbench abscissa", "other program")
    path.write_text(text)
    d = read_uff58(path)
    np.testing.assert_allclose(d.freq_hz[:2], [3.33222e-01, 6.66444e-01], rtol=1e-12)


def test_header_columns_follow_the_standard(tmp_path, frf):
    path = tmp_path / "frf.uff"
    _write(path, frf)
    lines = path.read_text().splitlines()
    n_data = (2 * FREQ.size + 3) // 4  # 4E20.12: two complex values per line
    block = 2 + 11 + n_data + 1
    assert len(lines) == 3 * block
    for k in range(3):
        b = lines[k * block : (k + 1) * block]
        assert b[0] == "    -1" and b[1] == "    58" and b[-1] == "    -1"
        assert all(1 <= len(s) <= 80 and s.strip() for s in b[2:7])  # records 1-5
        r6 = b[7]  # 2(I5,I10),2(1X,10A1,I10,I4)
        assert len(r6) == 80
        assert int(r6[0:5]) == 4  # function type: FRF
        assert int(r6[5:15]) == k + 1  # function identification number
        assert int(r6[20:30]) == 0  # load case: single point excitation
        assert r6[30] == " " and r6[31:41].strip() == "NONE"
        assert int(r6[41:51]) == NODES[k]
        assert int(r6[51:55]) == [1, -2, 3][k]
        assert r6[55] == " " and r6[56:66].strip() == "NONE"
        assert int(r6[66:76]) == 101 and int(r6[76:80]) == 1
        r7 = b[8]  # 3I10,3E13.5
        assert int(r7[0:10]) == 6  # complex double precision
        assert int(r7[10:20]) == FREQ.size
        assert int(r7[20:30]) == 1  # even spacing
        assert r7[30:43] == "  2.00000E+00" and r7[43:56] == "  1.25000E-01"
        assert float(r7[56:69]) == 0.0
        for r, (code, label, units) in zip(
            b[9:13],
            [
                (18, "Frequency", "Hz"),
                (12, "Acceleration", "m/s^2"),
                (13, "Force", "N"),
                (0, "NONE", "NONE"),
            ],
            strict=True,
        ):  # I10,3I5,2(1X,20A1)
            assert int(r[0:10]) == code
            assert r[25] == " " and r[46] == " "
            assert r[26:46].rstrip() == label and r[47:67].rstrip() == units
        data = b[13:-1]
        assert all(len(s) == 80 for s in data[:-1]) and len(data[-1]) == 40  # 945 is odd
        re0, im0 = float(data[0][0:20]), float(data[0][20:40])
        assert abs(complex(re0, im0) - frf[k, 0]) <= 1e-12 * abs(frf[k, 0])


def test_other_datasets_are_skipped(tmp_path, frf):
    path = tmp_path / "mixed.uff"
    _write(path, frf[:1], node_ids=[1], directions=[1])
    other = "    -1\n   151\nmodel\nNONE\n    -1\n"
    path.write_text(other + path.read_text() + other)
    records = read_uff58_records(path)
    assert len(records) == 1 and records[0].response_node == 1


def test_bad_inputs(tmp_path, frf):
    path = tmp_path / "bad.uff"
    with pytest.raises(ValueError, match="H: expected shape"):
        _write(path, frf[:, :-1])
    with pytest.raises(ValueError, match="node_ids"):
        _write(path, frf, node_ids=[1, 2])
    with pytest.raises(ValueError, match="directions"):
        _write(path, frf, directions=[1, 2, 7])
    with pytest.raises(ValueError, match="ref_direction"):
        _write(path, frf, ref_direction="W")
    uneven = FREQ.copy()
    uneven[10] += 0.01
    with pytest.raises(ValueError, match="freq_hz: expected evenly spaced"):
        write_uff58(path, uneven, frf, node_ids=NODES, directions=DIRS, ref_node=1, ref_direction=1)
    bad = frf.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="H: expected finite"):
        _write(path, bad)
    with pytest.raises(ValueError, match="ordinate"):
        _write(path, frf, ordinate="acceleration/voltage")
    with pytest.raises(ValueError, match="units"):
        _write(path, frf, units=("m/s^2 per newton squared", None))
    assert not path.exists()


def test_malformed_file_names_the_line(tmp_path, frf):
    path = tmp_path / "frf.uff"
    _write(path, frf[:1], node_ids=[1], directions=[1])
    lines = path.read_text().splitlines()
    lines[8] = lines[8][:10] + "      abc " + lines[8][20:]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"frf.uff:9: record 7"):
        read_uff58(path)


def test_atomic_write_leaves_nothing_on_failure(tmp_path, frf, monkeypatch):
    path = tmp_path / "frf.uff"
    path.write_text("old contents\n")

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        _write(path, frf)
    assert path.read_text() == "old contents\n"
    assert os.listdir(tmp_path) == ["frf.uff"]  # no temporary file left
    monkeypatch.undo()
    _write(path, frf)
    assert read_uff58(path).H.shape == (3, FREQ.size)


# -- geometry, coherence and estimator; binary 58b; pyuff on the npz twin ------------------


def _geometry(nodes=(101, 7, 2024)):
    from calib.frf.uff58 import UFFGeometry

    c, s = np.cos(0.3), np.sin(0.3)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    frames = np.stack([np.linalg.matrix_power(Rz, k) for k in range(len(nodes))])
    xyz = np.arange(3 * len(nodes), dtype=float).reshape(-1, 3) * 0.1
    return UFFGeometry(np.array(nodes), xyz, frames, tuple(f"n{k}" for k in nodes))


def test_geometry_coherence_and_estimator_round_trip(tmp_path, frf):
    path = tmp_path / "full.uff"
    coh = np.clip(np.abs(np.sin(np.outer([1.0, 2.0, 3.0], FREQ))), 0, 1)
    _write(path, frf, coherence=coh, geometry=_geometry(), estimator="H1")
    back = read_uff58(path)
    np.testing.assert_allclose(back.H, frf, rtol=5e-13)
    np.testing.assert_allclose(back.coherence, coh, rtol=5e-13, atol=1e-300)
    assert back.estimator == "H1" and len(back.coherence_records) == 3
    assert all(r.function_type == 6 for r in back.coherence_records)
    text = path.read_text()
    assert text.index("  2420") < text.index("  2411") < text.index("    58")
    with pytest.raises(ValueError, match="node 5: not in the geometry"):
        _write(tmp_path / "g.uff", frf, geometry=_geometry(), ref_node=5)
    with pytest.raises(ValueError, match="coherence: expected finite values in"):
        _write(tmp_path / "g.uff", frf, coherence=coh + 1.0)
    assert not (tmp_path / "g.uff").exists()


def test_binary_58b_gets_the_documented_error(tmp_path):
    path = tmp_path / "bin.uff"
    head = "    -1\n    58b     2         2         11         80          0          0\n"
    path.write_bytes(head.encode() + bytes(range(256)) * 4)  # binary data, no delimiter
    with pytest.raises(
        ValueError,
        match=r"bin.uff:2: binary dataset 58b is not supported; "
        r"export ASCII",
    ):
        read_uff58(path)


def _recording(n_sites: int = 3):
    """A stand-in for a ShakerRecording with what save_frf writes."""
    from types import SimpleNamespace

    rng = np.random.default_rng(2420)
    f = np.arange(0.0, 20.0, 0.25)
    lines = np.arange(8, f.size, 2)  # excited lines
    n = 3 * n_sites
    H = np.full((n, f.size), np.nan + 0j)
    H[:, lines] = rng.standard_normal((n, lines.size)) + 1j * rng.standard_normal((n, lines.size))
    coh = np.zeros((n, f.size))
    coh[:, lines] = rng.uniform(0.5, 1.0, (n, lines.size))
    frf = SimpleNamespace(freq_hz=f, H=H, coherence=coh, n_averages=4, estimator="robust")
    noise = SimpleNamespace(var_noise=np.abs(H) * 1e-4, var_distortion=np.abs(H) * 1e-5)
    names = tuple(f"loc{k + 1}.{a}" for k in range(n_sites) for a in "xyz")
    return SimpleNamespace(
        frf=frf,
        lines=lines,
        exact=H[:, lines],
        noise=noise,
        accel_names=names,
        fs=500.0,
        period=4.0,
        skip_periods=2,
        geometry=None,
    )


def test_pyuff_reads_geometry_reference_and_coherence_equal_to_the_npz_twin(tmp_path):
    pyuff = pytest.importorskip("pyuff", reason="pyuff not installed (pip install pyuff)")
    from bench.vibration.campaign import save_frf

    rec = _recording()
    geom = _geometry((1, 2, 3, 1000))
    npz = save_frf(rec, tmp_path / "t.npz", seed=3, series=False, geometry=geom)
    d = np.load(npz)
    assert str(d["estimator"]) == "robust"
    sets = pyuff.UFF(str(npz.with_suffix(".uff"))).read_sets()
    by_type = {}
    for s in sets:
        by_type.setdefault(s["type"], []).append(s)
    (cs,), (nodes,) = by_type[2420], by_type[2411]
    np.testing.assert_array_equal(nodes["node_nums"], geom.node_ids)
    xyz = np.column_stack([nodes["x"], nodes["y"], nodes["z"]])
    np.testing.assert_allclose(xyz, geom.coordinates, rtol=1e-15)
    # each node's displacement frame: rows 1-3 of its 2420 matrix are its axes
    for k, label in enumerate(nodes["disp_cs"]):
        M = cs["CS_matrices"][list(cs["CS_sys_labels"]).index(label)]
        np.testing.assert_allclose(M[:3].T, geom.frames[k], atol=1e-15)
    frfs = [s for s in by_type[58] if s["func_type"] == 4]
    cohs = [s for s in by_type[58] if s["func_type"] == 6]
    lines = d["lines"]
    assert len(frfs) == len(cohs) == d["H"].shape[0]
    for k, (h, c) in enumerate(zip(frfs, cohs, strict=True)):
        assert (h["ref_node"], h["ref_dir"]) == (1000, 1)  # +X of the driving point's frame
        assert (h["rsp_node"], h["rsp_dir"]) == (k // 3 + 1, k % 3 + 1)
        assert "estimator robust" in h["id4"]
        np.testing.assert_allclose(h["x"], d["freq_hz"][lines], rtol=1e-12)
        np.testing.assert_allclose(h["data"], d["H"][k, lines], rtol=5e-13)
        np.testing.assert_allclose(c["data"], d["coherence"][k, lines], rtol=5e-13)


def test_every_shaker_test_file_carries_its_geometry_and_true_reference(tmp_path):
    """A 12-posture test (not only the modal test) writes its nodes and the real push.

    The driving point's x axis must be the axis along which MuJoCo's shaker
    slide moves the armature towards the robot (read from the compiled
    model, not from the orientation formula the rig was built with).
    """
    import mujoco

    from bench.robot.a4 import a4_nominal
    from bench.static.plans import a4_posture_plan
    from bench.vibration.campaign import save_frf
    from bench.vibration.rig import EE_ACCELEROMETER, build_rig
    from bench.vibration.shaker_test import REFERENCE_NODE, Excitation, run_test
    from calib.frf.uff58 import read_uff58

    theta = a4_posture_plan()[4]
    rig = build_rig(a4_nominal(), theta, orientation="B", accelerometers=EE_ACCELEROMETER)
    exc = Excitation(period_s=1.0, n_periods=2, n_realizations=2)
    rec = run_test(rig, exc, np.random.default_rng(2))
    g = rec.geometry
    assert g is not None and tuple(g.node_ids) == (1, REFERENCE_NODE)
    d = mujoco.MjData(rig.model)
    d.qpos[:] = rig.qpos
    mujoco.mj_kinematics(rig.model, d)
    ee = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    np.testing.assert_allclose(g.coordinates[0], d.site_xpos[ee], atol=1e-12)
    slide = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_JOINT, "shaker_slide")
    axis = d.xaxis[slide]
    cos = float(g.frames[1][:, 0] @ axis)
    assert abs(abs(cos) - 1.0) < 1e-9  # the push is along the slide
    # the push points from the shaker to the robot: the driving point lies ahead of the armature
    arm = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_BODY, "shaker_armature")
    assert float((g.coordinates[1] - d.xpos[arm]) @ g.frames[1][:, 0]) > 0
    npz = save_frf(rec, tmp_path / "posture-05.npz", seed=2, series=False)
    uff = read_uff58(npz.with_suffix(".uff"))
    assert (uff.ref_node, uff.ref_direction) == (REFERENCE_NODE, 1)
    np.testing.assert_array_equal(uff.node_ids, [1, 1, 1])
