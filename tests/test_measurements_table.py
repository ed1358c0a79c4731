"""The one-row-per-posture measurement table (calib.io.measurements_table).

Attitudes are checked against scipy's rotation code, not calib's: roll-pitch-yaw
in the URDF convention (extrinsic x-y-z) and Hamilton quaternions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib.errors import CalibInputError
from calib.io import read_measurements, write_measurements
from calib.io.measurements_table import (
    joint_names,
    measurement_table_to_csv,
    read_measurement_table,
    write_measurement_table,
)
from calib.kinematics.chain import site_positions, slot_poses
from calib.kinematics.transforms import matrix_from_euler_zyx
from calib.static.measurements import MeasurementSet
from tests.models import rprprr_random, six_r_perturbed


@pytest.fixture
def model():
    return six_r_perturbed(np.random.default_rng(3))


def _points(model, rng, n_post=5, drop=()):
    """Every site at ``n_post`` postures, exact positions, minus the (posture, site) in drop."""
    V = rng.uniform(-2, 2, (n_post, model.n_joints))
    post, site, rows, pos = [], [], [], []
    for q in range(n_post):
        for s in model.sites:
            if (q, s.name) in drop:
                continue
            post.append(f"p{q}")
            site.append(s.name)
            rows.append(V[q])
            pos.append(site_positions(model, V[q : q + 1], s.name)[0])
    return MeasurementSet(tuple(post), tuple(site), np.array(rows), np.array(pos))


def _same(a: MeasurementSet, b: MeasurementSet) -> None:
    assert a.posture == b.posture and a.site == b.site
    np.testing.assert_array_equal(a.readings, b.readings)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.attitude, b.attitude)


def test_table_round_trip_and_same_set_as_per_site_csv(tmp_path, model):
    rng = np.random.default_rng(0)
    data = _points(model, rng, drop={(1, model.sites[0].name), (3, model.sites[-1].name)})
    path = tmp_path / "table.csv"
    write_measurement_table(data, model, path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[: 1 + model.n_joints] == ["posture", *(f"q_{j}" for j in joint_names(model))]
    assert len(path.read_text().splitlines()) == 1 + 5  # one row per posture
    back = read_measurement_table(path, model)
    _same(back, data)
    # the generic reader dispatches on the header, and the per-site CSV gives the same set
    _same(read_measurements(path, model), data)
    write_measurements(data, model, tmp_path / "sites.csv")
    _same(read_measurements(tmp_path / "sites.csv", model), data)
    # a missing marker is an empty cell, not a row of NaN
    row = path.read_text().splitlines()[2].split(",")
    assert row[1 + model.n_joints : 4 + model.n_joints] == ["", "", ""]


def test_columns_in_any_order_and_posture_column_optional(tmp_path, model):
    rng = np.random.default_rng(1)
    data = _points(model, rng, n_post=3)
    lines = measurement_table_to_csv(data, model).splitlines()
    cells = [line.split(",") for line in lines]
    order = [*reversed(range(1, len(cells[0])))]  # drop "posture", reverse the rest
    text = "\n".join(",".join(c[i] for i in order) for c in cells) + "\n"
    (tmp_path / "t.csv").write_text("# exported by a tracker\n" + text)
    back = read_measurements(tmp_path / "t.csv", model)
    assert back.posture[0] == "1" and back.posture[-1] == "3"
    np.testing.assert_array_equal(back.position, data.position)
    assert back.lines[0] == 3  # comment line 1, header line 2


def _pose_model():
    m = rprprr_random(np.random.default_rng(5))
    from dataclasses import replace

    return replace(m, sites=m.sites[:1])


@pytest.mark.parametrize("form", ["rpy", "quaternion", "rpy-unprefixed"])
def test_six_d_poses_match_scipy(tmp_path, form):
    model = _pose_model()
    rng = np.random.default_rng(7)
    V = rng.uniform(-1, 1, (6, model.n_joints))
    s = model.sites[0]
    T = slot_poses(model, V, s.link)
    p = T[:, :3, :3] @ s.xyz + T[:, :3, 3]
    rot = Rotation.from_matrix(T[:, :3, :3])
    jn = [f"q_{j}" for j in joint_names(model)]
    if form == "quaternion":
        xyzw = rot.as_quat()  # scipy: scalar last
        cols = [f"{s.name}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        vals = np.column_stack([p, xyzw[:, 3], xyzw[:, :3]])
    else:
        rpy = rot.as_euler("xyz")  # extrinsic x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)
        prefix = "" if form == "rpy-unprefixed" else f"{s.name}."
        cols = [f"{prefix}{c}" for c in ("x", "y", "z", "roll", "pitch", "yaw")]
        vals = np.column_stack([p, rpy])
    lines = [",".join([*jn, *cols])]
    lines += [",".join(repr(float(x)) for x in [*V[i], *vals[i]]) for i in range(len(V))]
    (tmp_path / "poses.csv").write_text("\n".join(lines) + "\n")
    data = read_measurements(tmp_path / "poses.csv", model)
    assert data.has_attitude.all() and data.has_position.all()
    np.testing.assert_allclose(data.position, p, atol=1e-15)
    np.testing.assert_allclose(matrix_from_euler_zyx(data.attitude), T[:, :3, :3], atol=1e-13)
    # and the table writer's own output reads back to the same angles
    write_measurement_table(data, model, tmp_path / "again.csv", attitude=form.split("-")[0])
    back = read_measurements(tmp_path / "again.csv", model)
    np.testing.assert_allclose(back.attitude, data.attitude, atol=1e-13)


BAD = [
    ("q_joint1,q_joint9,m1.x,m1.y,m1.z", "1:", "missing q_joint2"),
    ("posture,{q},m1.x,m1.y,m1.z,speed", "1:", "unknown column 'speed'"),
    ("posture,{q},m1.x,m1.y", "1:", "m1.z missing"),
    (
        "posture,{q},m1.x,m1.y,m1.z,m1.roll,m1.pitch,m1.yaw,m1.qw,m1.qx,m1.qy,m1.qz",
        "1:",
        "not both",
    ),
]


def _model_with_marker(model):
    from dataclasses import replace

    from calib.kinematics.model import Site

    return replace(model, sites=(Site("m1", model.n_joints + 1, np.array([0.01, 0.0, 0.1])),))


@pytest.mark.parametrize(("header", "where", "fragment"), BAD)
def test_bad_headers_name_file_line_and_column(tmp_path, model, header, where, fragment):
    m = _model_with_marker(model)
    q = ",".join(f"q_{j}" for j in joint_names(m))
    path = tmp_path / "bad.csv"
    path.write_text(header.format(q=q) + "\n" + ",".join(["1"] * 20) + "\n")
    with pytest.raises(CalibInputError) as e:
        read_measurement_table(path, m)
    msg = str(e.value)
    assert msg.startswith(f"{path}:{where}") and fragment in msg and "\n" not in msg


def _write(path: Path, m, rows: list[str]) -> Path:
    q = ",".join(f"q_{j}" for j in joint_names(m))
    path.write_text(
        "\n".join([f"posture,{q},m1.x,m1.y,m1.z,m1.qw,m1.qx,m1.qy,m1.qz", *rows]) + "\n"
    )
    return path


@pytest.mark.parametrize(
    ("row", "fragment"),
    [
        ("a,{q},1,2,,1,0,0,0", "position partly empty"),
        ("a,{q},1,2,3,0.9,0,0,0", "quaternion (qw, qx, qy, qz) has norm 0.9"),
        ("a,{q},1,2,x,1,0,0,0", "column 'm1.z': expected a finite number, got 'x'"),
        ("a,{q},,,,,,,", "no site measured in this posture"),
        ("a,{q},1,2,3", "cells as in the header"),
    ],
)
def test_bad_rows_name_file_line_and_column(tmp_path, model, row, fragment):
    m = _model_with_marker(model)
    q = ",".join(["0.1"] * m.n_joints)
    good = f"ok,{q},1,2,3,1,0,0,0"
    path = _write(tmp_path / "bad.csv", m, [good, row.format(q=q)])
    with pytest.raises(CalibInputError) as e:
        read_measurement_table(path, m)
    msg = str(e.value)
    assert msg.startswith(f"{path}:3:") and fragment in msg, msg


def test_duplicate_posture_and_empty_label(tmp_path, model):
    m = _model_with_marker(model)
    q = ",".join(["0.1"] * m.n_joints)
    path = _write(tmp_path / "dup.csv", m, [f"a,{q},1,2,3,1,0,0,0", f"a,{q},1,2,3,1,0,0,0"])
    with pytest.raises(CalibInputError, match=r"dup.csv:3: posture 'a' already appears at line 2"):
        read_measurement_table(path, m)
    path = _write(tmp_path / "empty.csv", m, [f",{q},1,2,3,1,0,0,0"])
    with pytest.raises(CalibInputError, match=r"empty.csv:2: column 'posture'"):
        read_measurement_table(path, m)
