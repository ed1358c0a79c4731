"""Tests of :mod:`calib.io`: model TOML, measurement CSV, JSON and atomic writes."""

from __future__ import annotations

import json
import math
import os
import pickle
import re
from pathlib import Path

import numpy as np
import pytest

import calib.io as cio
import calib.io.atomic as atomic
import calib.io.measurements_write as measurements_write
import calib.io.model_toml as model_toml
from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel, Site
from calib.static.measurements import MeasurementSet

IN = 0.0254  # m per inch
DEG = math.pi / 180.0  # rad per degree

#: GE A4 shape slots (a, b, c [in], alpha, beta, gamma [deg]).
A4_SHAPE = [
    (15.080, -8.500, 10.540, 0.0, 0.0, 0.0),
    (0.0, 15.750, 0.0, 0.0, 0.0, 0.0),
    (0.0, 11.810, 0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 1.500, 0.0, 0.0, 0.0),
    (0.875, -0.125, 3.000, 171.0, 0.0, 90.0),
]
A4_THETA0 = [90.0, -117.0, 0.25, 200.0]  # deg, deg, in, deg
A4_K = [0.0072, 0.0072, 2e-5, 0.0072]  # deg or in per count
A4_SITES = {"ball1": (1.0, 0.0, 0.0), "ball2": (0.0, 1.0, 0.0), "ball3": (0.0, 0.0, 1.0)}


def a4_model(poly: np.ndarray | None = None, estimate: tuple[str, ...] = ()) -> RobotModel:
    """The A4 from the tables above, converted to SI here (independently of calib.io)."""
    joint = np.array([DEG, DEG, IN, DEG])
    shape = np.array(A4_SHAPE)
    shape[:, :3] *= IN
    shape[:, 3:] *= DEG
    sites = tuple(
        Site(name, 5, np.array(xyz) * IN, estimate=name in estimate)
        for name, xyz in A4_SITES.items()
    )
    return RobotModel(
        "GE A4",
        "RRPR",
        shape,
        np.array(A4_THETA0) * joint,
        np.array(A4_K) * joint,
        poly=np.zeros((4, 0)) if poly is None else np.asarray(poly) * joint[:, None],
        sites=sites,
        length_unit="in",
        angle_unit="deg",
    )


A4_TOML = """\
format = "calbench-model/1"
name = "GE A4"
joints = "RRPR"
length_unit = "in"
angle_unit = "deg"

[[shape]]  # slot 1
a = 15.080
b = -8.500
c = 10.540
alpha = 0.0
beta = 0.0
gamma = 0.0

[[shape]]
a = 0.0
b = 15.750
c = 0
alpha = 0
beta = 0
gamma = 0

[[shape]]
a = 0
b = 11.810
c = 0
alpha = 0
beta = 0
gamma = 0

[[shape]]
a = 0
b = 0
c = 1.5
alpha = 0
beta = 0
gamma = 0

[[shape]]
a = 0.875
b = -0.125
c = 3.000
alpha = 171.0
beta = 0.0
gamma = 90.0

[[transducer]]
theta0 = 90.0
k = 0.0072

[[transducer]]
theta0 = -117
k = 0.0072

[[transducer]]
theta0 = 0.25
k = 2e-5

[[transducer]]
theta0 = 200.0
k = 0.0072

[sites.ball1]
link = 5
xyz = [1.0, 0.0, 0.0]

[sites.ball2]
link = 5
xyz = [0.0, 1.0, 0.0]
estimate = true

[sites.ball3]
link = 5
xyz = [0.0, 0.0, 1.0]
"""


def line_of(text: str, needle: str, nth: int = 1) -> int:
    """1-based line of the ``nth`` line of ``text`` that contains ``needle``."""
    hits = [i for i, line in enumerate(text.split("\n"), 1) if needle in line]
    return hits[nth - 1]


def expect_error(path: Path, line: int | None, *fragments: str) -> CalibInputError:
    """The CalibInputError of reading ``path``; check its location and fragments."""
    reader = cio.read_model if path.suffix == ".toml" else lambda p: cio.read_measurements(p, A4)
    with pytest.raises(CalibInputError) as info:
        reader(path)
    err = info.value
    text = str(err)
    assert "\n" not in text
    prefix = f"{path}:{line}: " if line is not None else f"{path}: "
    assert text.startswith(prefix), text
    assert err.path == str(path) and err.line == line
    for fragment in fragments:
        assert fragment in text, text
    return err


A4 = a4_model()


# -- errors ------------------------------------------------------------------------------


def test_error_str_and_attributes():
    assert str(CalibInputError("bad", path="m.toml", line=3)) == "m.toml:3: bad"
    assert str(CalibInputError("bad", path="m.toml")) == "m.toml: bad"
    assert str(CalibInputError("--params: bad")) == "--params: bad"
    err = CalibInputError("two\nlines", path="f.csv", line=9)
    assert isinstance(err, ValueError) and str(err) == "f.csv:9: two lines"
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.path, back.line) == (str(err), "f.csv", 9)


# -- model file: reading -------------------------------------------------------------------


def test_read_model_si_values(tmp_path):
    path = tmp_path / "a4.toml"
    path.write_text(A4_TOML)
    m = cio.read_model(path)
    assert (m.name, m.joints, m.length_unit, m.angle_unit) == ("GE A4", "RRPR", "in", "deg")
    # file value times the unit factor, in floats, exactly as code builds a model
    assert m.shape[0, 0] == 15.08 * 0.0254
    assert m.shape[4, 3] == 171 * (math.pi / 180) and m.k[0] == 0.0072 * (math.pi / 180)
    assert m.k[2] == 2e-5 * 0.0254
    assert np.array_equal(m.vector(), a4_model(estimate=("ball2",)).vector())
    np.testing.assert_allclose(m.shape[0, :3], np.array([15.08, -8.5, 10.54]) * IN, rtol=1e-15)
    np.testing.assert_allclose(m.shape[4, 3:], np.array([171.0, 0.0, 90.0]) * DEG, rtol=1e-15)
    np.testing.assert_allclose(m.theta0, [90 * DEG, -117 * DEG, 0.25 * IN, 200 * DEG], rtol=1e-15)
    np.testing.assert_allclose(m.k, [0.0072 * DEG, 0.0072 * DEG, 2e-5 * IN, 0.0072 * DEG])
    assert m.k[0] == pytest.approx(0.0072 * math.pi / 180, rel=1e-15)
    assert m.k[2] == pytest.approx(2e-5 * 0.0254, rel=1e-15)
    np.testing.assert_allclose(m.vector(), a4_model(estimate=("ball2",)).vector(), rtol=1e-15)
    assert [s.name for s in m.sites] == ["ball1", "ball2", "ball3"]
    assert [s.estimate for s in m.sites] == [False, True, False]
    np.testing.assert_allclose(m.site("ball2").xyz, [0.0, IN, 0.0], rtol=1e-15)
    assert m.poly.shape == (4, 0)


def test_read_model_poly_and_prismatic_units(tmp_path):
    text = A4_TOML.replace("k = 0.0072\n", "k = 0.0072\npoly = [0.5, 0.25]\n")
    text = text.replace("k = 2e-5\n", "k = 2e-5\npoly = [1e-9, -2]\n")
    path = tmp_path / "poly.toml"
    path.write_text(text)
    m = cio.read_model(path)
    assert m.poly.shape == (4, 2)
    np.testing.assert_allclose(m.poly[2], [1e-9 * IN, -2 * IN], rtol=1e-15)  # prismatic: in
    np.testing.assert_allclose(m.poly[0], [0.5 * DEG, 0.25 * DEG], rtol=1e-15)  # revolute: deg
    assert m.poly_degree == 3


# -- model file: round trips -----------------------------------------------------------------


def assert_same_model(a: RobotModel, b: RobotModel) -> None:
    assert np.array_equal(a.vector(), b.vector())
    assert np.array_equal(np.signbit(a.vector()), np.signbit(b.vector()))
    assert (a.name, a.joints, a.length_unit, a.angle_unit) == (
        b.name,
        b.joints,
        b.length_unit,
        b.angle_unit,
    )
    assert a.poly.shape == b.poly.shape
    assert [(s.name, s.link, s.estimate) for s in a.sites] == [
        (s.name, s.link, s.estimate) for s in b.sites
    ]
    for sa, sb in zip(a.sites, b.sites, strict=True):
        assert np.array_equal(sa.xyz, sb.xyz)


def perturbed(model: RobotModel, seed: int = 0) -> RobotModel:
    """Every parameter perturbed by ~1e-3 relative: arbitrary floats, like a calibration."""
    rng = np.random.default_rng(seed)
    v = model.vector()
    return model.with_vector(v * (1 + 1e-3 * rng.standard_normal(v.size)) + 1e-9 * (v == 0))


def round_trip(model: RobotModel, path: Path) -> RobotModel:
    cio.write_model(model, path)
    return cio.read_model(path)


def test_model_round_trip_bit_identical(tmp_path):
    m = a4_model()
    assert_same_model(round_trip(m, tmp_path / "a4.toml"), m)
    text = (tmp_path / "a4.toml").read_text()
    assert text.startswith("# written by calbench\n")
    assert "a = 15.08\n" in text and "alpha = 171.0\n" in text and "k = 2e-05\n" in text
    assert text == cio.model_to_toml(m)


def test_model_round_trip_calibrated_values(tmp_path):
    # values that are no float times 0.0254: ~1 in 10 would fail with float(text) * factor
    m = perturbed(a4_model(estimate=("ball1", "ball3")), seed=2)
    assert_same_model(round_trip(m, tmp_path / "cal.toml"), m)
    numbers = re.findall(r"-?[0-9][0-9.]*(?:e[-+]?[0-9]+)?", (tmp_path / "cal.toml").read_text())
    digits = [len(t.split("e")[0].strip("-").replace(".", "").lstrip("0")) for t in numbers]
    assert max(digits) == 20  # unreachable values use the exact 20-digit form


@pytest.mark.parametrize(
    ("length_unit", "angle_unit"), [("in", "deg"), ("mm", "rad"), ("m", "deg")]
)
def test_csv_round_trip_of_arbitrary_floats(tmp_path, length_unit, angle_unit):
    rng = np.random.default_rng(4)
    N = 3000
    big = rng.uniform(-1, 1, (N, 3)) * 10.0 ** rng.uniform(-12, 12, (N, 3))
    data = MeasurementSet(
        tuple(f"q{i}" for i in range(N)),
        ("ball1",) * N,
        rng.uniform(-1e4, 1e4, (N, 4)),
        big,
        rng.uniform(-1, 1, (N, 3)) * 10.0 ** rng.uniform(-9, 1, (N, 3)),
        rng.uniform(0, 1e3, N),
    )
    units = {"length_unit": length_unit, "angle_unit": angle_unit}
    model = RobotModel("u", "RRPR", A4.shape, A4.theta0, A4.k, sites=A4.sites, **units)
    cio.write_measurements(data, model, tmp_path / "big.csv")
    # arbitrary floats (up to 1e12 m): beyond the plausibility bounds on purpose
    back = cio.read_measurements(tmp_path / "big.csv", model, check_plausible=False)
    for name in ("readings", "position", "attitude", "weight"):
        assert np.array_equal(getattr(back, name), getattr(data, name)), name


def test_model_round_trip_poly_and_estimated_sites(tmp_path):
    poly = np.array([[1e-7, -3e-10], [2e-7, 0.0], [-5e-9, 1e-12], [0.0, 4e-11]])
    m = perturbed(a4_model(poly=poly, estimate=("ball2",)), seed=2)
    back = round_trip(m, tmp_path / "poly.toml")
    assert_same_model(back, m)
    assert [s.estimate for s in back.sites] == [False, True, False]
    assert back.poly.shape == (4, 2)


def test_model_round_trip_mm_rad_and_odd_names(tmp_path):
    rng = np.random.default_rng(3)
    m = RobotModel(
        'arm "X" \\ 2',
        "PRR",
        rng.uniform(-1, 1, (4, 6)),
        [-0.0, 1.2345678901234567, -2.5],
        [1e-6, -3.3e-4, 7.7e-5],
        poly=rng.uniform(-1e-9, 1e-9, (3, 1)),
        sites=(Site("tool tip", 4, [0.1, -0.2, 1e-12], True), Site("s.2", 2, [0, 0, 0])),
        length_unit="mm",
        angle_unit="rad",
    )
    assert_same_model(round_trip(m, tmp_path / "mm.toml"), m)


# -- model file: bad input -------------------------------------------------------------------


def write_toml(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "model.toml"
    path.write_text(text)
    return path


def test_model_unknown_key_in_shape(tmp_path):
    text = A4_TOML.replace("b = 15.750\n", "b = 15.750\ndelta = 1.0\n")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "delta"), "[[shape]] table 2", "'delta'", "alpha")


def test_model_missing_shape_key(tmp_path):
    text = A4_TOML.replace("b = 11.810\n", "")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "[[shape]]", 3), "[[shape]] table 3", "missing key 'b'")


def test_model_wrong_number_of_shape_tables(tmp_path):
    start = A4_TOML.index("[[shape]]\na = 0\nb = 0\n")
    end = A4_TOML.index("[[shape]]\na = 0.875")
    text = A4_TOML[:start] + A4_TOML[end:]
    path = write_toml(tmp_path, text)
    msg = "joints = 'RRPR' has 4 joints, so 5 [[shape]] tables are expected, found 4"
    expect_error(path, 3, msg)


def test_model_wrong_number_of_transducer_tables(tmp_path):
    text = A4_TOML.replace("[[transducer]]\ntheta0 = 200.0\nk = 0.0072\n", "")
    expect_error(write_toml(tmp_path, text), 3, "4 [[transducer]] tables are expected, found 3")


def test_model_bad_format_string(tmp_path):
    text = A4_TOML.replace("calbench-model/1", "calbench-model/2")
    expect_error(write_toml(tmp_path, text), 1, "format", "'calbench-model/1'", "model/2")
    text = A4_TOML.replace('format = "calbench-model/1"\n', "")
    expect_error(write_toml(tmp_path, text), None, "format", "'calbench-model/1'")


def test_model_toml_syntax_error(tmp_path):
    text = A4_TOML.replace('joints = "RRPR"', "joints = RRPR")
    expect_error(write_toml(tmp_path, text), 3, "TOML syntax error")


def test_model_unknown_top_level_key(tmp_path):
    text = A4_TOML.replace('angle_unit = "deg"\n', 'angle_unit = "deg"\nunits = "in"\n')
    expect_error(write_toml(tmp_path, text), 6, "unknown key 'units'", "length_unit")


def test_model_string_for_number_and_non_finite(tmp_path):
    text = A4_TOML.replace("c = 10.540", 'c = "10.540"')
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "c = "), "[[shape]] table 1, c", "expected a finite number")
    text = A4_TOML.replace("theta0 = 0.25", "theta0 = nan")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "nan"), "[[transducer]] table 3, theta0", "finite number")


def test_model_zero_k(tmp_path):
    text = A4_TOML.replace("k = 2e-5", "k = -0e0")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "k = -0e0"), "[[transducer]] table 3, k", "nonzero")
    text = A4_TOML.replace("k = 2e-5", "k = 1e-330")  # nonzero text, zero after conversion
    expect_error(write_toml(tmp_path, text), line_of(text, "1e-330"), "nonzero")


def test_model_inconsistent_poly(tmp_path):
    text = A4_TOML.replace("k = 2e-5", "k = 2e-5\npoly = [1e-9]")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "poly"), "[[transducer]] table 3", "same number of poly")


def test_model_site_errors(tmp_path):
    text = A4_TOML.replace("[sites.ball2]\nlink = 5", "[sites.ball2]\nlink = 6")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "link = 6"), "[sites.ball2], link", "1..5", "6")
    text = A4_TOML.replace("xyz = [0.0, 0.0, 1.0]", "xyz = [0.0, 1.0]")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "xyz = [0.0, 1.0]"), "[sites.ball3], xyz", "three numbers")
    text = A4_TOML.replace("xyz = [0.0, 0.0, 1.0]", "xyz = [0.0, 0.0, 1.0]\nmass = 2")
    path = write_toml(tmp_path, text)
    expect_error(path, line_of(text, "mass"), "[sites.ball3]", "unknown key 'mass'")


def test_model_bad_joints_and_units(tmp_path):
    path = write_toml(tmp_path, A4_TOML.replace('"RRPR"', '"RRXR"'))
    expect_error(path, 3, "joints", "R or P", "'RRXR'")
    path = write_toml(tmp_path, A4_TOML.replace('"in"', '"cm"'))
    expect_error(path, 4, "length_unit", "'in'", "'cm'")


def test_model_missing_file(tmp_path):
    expect_error(tmp_path / "nope.toml", None, "cannot read")


# -- measurement file ------------------------------------------------------------------------

A4_CSV = """\
# GE A4 test data
posture,site,V1,V2,V3,V4,x,y,z,phi1,phi2,phi3,weight
p1,ball1,100,200,300,400,10.0,20.0,5.0,,,,
p1,ball2,100,200,300,400,11.0,20.0,5.0,,,,2

p2,ball1,-50,10.5,0,7,9.0,19.0,4.0,1,2,3,
# a comment inside
p2,ball3,-50,10.5,0,7,,,,10,20,30,0.5
"""


def write_csv(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "data.csv"
    path.write_text(text)
    return path


def test_read_measurements_values(tmp_path):
    path = write_csv(tmp_path, A4_CSV)
    d = cio.read_measurements(path, A4)
    assert d.source == str(path)
    assert d.lines.tolist() == [3, 4, 6, 8]
    assert d.posture == ("p1", "p1", "p2", "p2")
    assert d.site == ("ball1", "ball2", "ball1", "ball3")
    assert np.array_equal(d.readings[2], [-50, 10.5, 0, 7])
    np.testing.assert_allclose(d.position[0], np.array([10, 20, 5]) * IN, rtol=1e-15)
    assert np.isnan(d.position[3]).all() and np.isnan(d.attitude[:2]).all()
    np.testing.assert_allclose(d.attitude[3], np.array([10, 20, 30]) * DEG, rtol=1e-15)
    assert d.weight.tolist() == [1.0, 2.0, 1.0, 0.5]
    assert d.has_position.tolist() == [True, True, True, False]
    assert d.has_attitude.tolist() == [False, False, True, True]


def random_measurements(with_attitude: bool, with_weight: bool, seed: int = 0) -> MeasurementSet:
    """4 postures x 3 sites of arbitrary floats; some points position- or attitude-only."""
    rng = np.random.default_rng(seed)
    posture = tuple(f"q{i // 3}" for i in range(12))
    site = tuple(["ball1", "ball2", "ball3"] * 4)
    readings = np.repeat(rng.uniform(-3000, 3000, (4, 4)), 3, axis=0)
    position = rng.uniform(-1, 1, (12, 3))
    attitude = np.full((12, 3), np.nan)
    if with_attitude:
        attitude = rng.uniform(-np.pi, np.pi, (12, 3))
        position[[1, 5]] = np.nan  # attitude only
        attitude[[0, 4, 7]] = np.nan  # position only
    weight = rng.uniform(0, 3, 12) if with_weight else None
    return MeasurementSet(posture, site, readings, position, attitude, weight)


@pytest.mark.parametrize(("with_attitude", "with_weight"), [(False, False), (True, True)])
def test_measurements_round_trip_bit_identical(tmp_path, with_attitude, with_weight):
    data = random_measurements(with_attitude, with_weight)
    path = tmp_path / "out.csv"
    cio.write_measurements(data, A4, path)
    text = path.read_text()
    header = text.split("\n")[0].split(",")
    assert header[:9] == ["posture", "site", "V1", "V2", "V3", "V4", "x", "y", "z"]
    assert ("phi1" in header) == with_attitude and ("weight" in header) == with_weight
    assert text == cio.measurements_to_csv(data, A4)
    back = cio.read_measurements(path, A4)
    assert back.posture == data.posture and back.site == data.site
    assert np.array_equal(back.readings, data.readings)
    assert np.array_equal(back.position, data.position, equal_nan=True)
    assert np.array_equal(back.attitude, data.attitude, equal_nan=True)
    assert np.array_equal(back.weight, data.weight)
    assert back.lines.tolist() == list(range(2, 14))


def test_measurements_round_trip_of_hand_file_and_mm_model(tmp_path):
    data = cio.read_measurements(write_csv(tmp_path, A4_CSV), A4)
    text = cio.measurements_to_csv(data, A4)
    assert text.split("\n")[1] == "p1,ball1,100.0,200.0,300.0,400.0,10.0,20.0,5.0,,,,1.0"
    mm = RobotModel("mm", "RRPR", A4.shape, A4.theta0, A4.k, sites=A4.sites, length_unit="mm")
    cio.write_measurements(data, mm, tmp_path / "mm.csv")
    back = cio.read_measurements(tmp_path / "mm.csv", mm)
    assert np.array_equal(back.position, data.position, equal_nan=True)
    assert np.array_equal(back.attitude, data.attitude, equal_nan=True)


def test_measurements_odd_labels_round_trip(tmp_path):
    labels = ("p,1", "#2", 'say "hi"')
    data = MeasurementSet(labels, ("ball1",) * 3, np.zeros((3, 4)), np.ones((3, 3)))
    cio.write_measurements(data, A4, tmp_path / "odd.csv")
    back = cio.read_measurements(tmp_path / "odd.csv", A4)
    assert back.posture == labels and back.lines.tolist() == [2, 3, 4]


def test_measurements_float_format(tmp_path):
    data = random_measurements(True, True)
    path = tmp_path / "short.csv"
    cio.write_measurements(data, A4, path, float_format="%.6f")
    row = path.read_text().split("\n")[1].split(",")
    assert all(len(c.split(".")[1]) == 6 for c in row[2:] if c)
    back = cio.read_measurements(path, A4)
    np.testing.assert_allclose(back.readings, data.readings, atol=1e-6)
    np.testing.assert_allclose(back.position, data.position, atol=1e-6 * IN)
    np.testing.assert_allclose(back.attitude, data.attitude, atol=1e-6 * DEG)
    with pytest.raises(ValueError, match="float_format"):
        cio.measurements_to_csv(data, A4, float_format="{:.3f}")


def csv_error(tmp_path, text: str, line: int | None, *fragments: str) -> str:
    return str(expect_error(write_csv(tmp_path, text), line, *fragments))


def test_csv_missing_column(tmp_path):
    text = A4_CSV.replace(",z,", ",").replace(",5.0,", ",").replace(",4.0,", ",")
    text = text.replace(",,,,,", ",,,,")
    csv_error(tmp_path, text, 2, "missing column(s) 'z'", "posture, site, V1, V2, V3, V4, x")


def test_csv_wrong_joint_count(tmp_path):
    text = A4_CSV.replace("V3,V4,", "V3,")
    csv_error(tmp_path, text, 2, "4 joints", "V1, V2, V3, V4", "found V1, V2, V3")


def test_csv_unknown_and_duplicate_columns(tmp_path):
    csv_error(tmp_path, A4_CSV.replace(",weight", ",temp"), 2, "unknown column(s) 'temp'")
    csv_error(tmp_path, A4_CSV.replace(",weight", ",x"), 2, "column 'x' appears twice")


def test_csv_site_not_in_model(tmp_path):
    text = A4_CSV.replace("p2,ball3", "p2,ball4")
    msg = csv_error(tmp_path, text, 8)
    assert msg.endswith(": site 'ball4' is not in the model (sites: ball1, ball2, ball3)")


def test_csv_nan_and_non_numeric_cells(tmp_path):
    text = A4_CSV.replace("9.0,19.0,4.0", "9.0,nan,4.0")
    msg = csv_error(tmp_path, text, 6)
    assert msg == f"{tmp_path / 'data.csv'}:6: column 'y': expected a finite number, got 'nan'"
    csv_error(tmp_path, A4_CSV.replace("10,20,30", "10,inf,30"), 8, "'phi2'", "'inf'")
    csv_error(tmp_path, A4_CSV.replace("-50,10.5,0,7,9.0", "-50,10.5,x,7,9.0"), 6, "'V3'", "'x'")


def test_csv_partial_position_and_no_measurement(tmp_path):
    text = A4_CSV.replace("11.0,20.0,5.0", "11.0,,5.0")
    csv_error(tmp_path, text, 4, "position is partly empty", "y empty", "x, z given")
    text = A4_CSV.replace("1,2,3,\n", "1,,,\n")
    csv_error(tmp_path, text, 6, "attitude is partly empty")
    text = A4_CSV.replace("10,20,30,0.5", ",,,0.5")
    csv_error(tmp_path, text, 8, "neither a position")


def test_csv_duplicate_point(tmp_path):
    text = A4_CSV + "p1,ball2,100,200,300,400,1,2,3,,,,\n"
    csv_error(tmp_path, text, 9, "posture 'p1', site 'ball2'", "line 4")


def test_csv_inconsistent_readings(tmp_path):
    text = A4_CSV.replace("p1,ball2,100,200,", "p1,ball2,100,201,")
    csv_error(tmp_path, text, 4, "posture 'p1'", "line 3", "V2 = 201 here, 200 there")


def test_csv_negative_weight(tmp_path):
    text = A4_CSV.replace(",0.5\n", ",-0.5\n")
    csv_error(tmp_path, text, 8, "column 'weight'", ">= 0", "'-0.5'")


def test_csv_empty_header_only_and_ragged(tmp_path):
    csv_error(tmp_path, "", None, "empty", "posture, site, V1")
    csv_error(tmp_path, "# only a comment\n\n", None, "empty")
    header_only = "# c\nposture,site,V1,V2,V3,V4,x,y,z\n"
    csv_error(tmp_path, header_only, 2, "no data rows")
    csv_error(tmp_path, A4_CSV.replace(",,,,2\n", ",,,2\n"), 4, "expected 13 cells", "got 12")


# -- JSON ----------------------------------------------------------------------------------


def test_write_json_numpy_and_nan(tmp_path):
    path = tmp_path / "r.json"
    obj = {"rms": np.float64(1.5), "n": np.int64(3), "v": np.arange(3.0), "none": None}
    cio.write_json(obj, path)
    assert json.loads(path.read_text()) == {"rms": 1.5, "n": 3, "v": [0.0, 1.0, 2.0], "none": None}
    with pytest.raises(ValueError, match=r"\['res'\]\[1\]\['s'\]\[2\]"):
        cio.write_json({"res": [{}, {"s": np.array([1.0, 2.0, np.nan])}]}, tmp_path / "x.json")
    assert sorted(os.listdir(tmp_path)) == ["r.json"]


# -- atomic writes -----------------------------------------------------------------------------


def writers(tmp_path: Path):
    data = random_measurements(True, True)
    return [
        (model_toml, "model_to_toml", lambda p: cio.write_model(A4, p), "m.toml"),
        (
            measurements_write,
            "measurements_to_csv",
            lambda p: cio.write_measurements(data, A4, p),
            "d.csv",
        ),
    ]


@pytest.mark.parametrize("which", [0, 1])
def test_atomic_write_serializer_fails(tmp_path, monkeypatch, which):
    module, name, write, file = writers(tmp_path)[which]

    def boom(*args, **kwargs):
        raise RuntimeError("serializer failed")

    monkeypatch.setattr(module, name, boom)
    with pytest.raises(RuntimeError):
        write(tmp_path / file)
    assert os.listdir(tmp_path) == []
    (tmp_path / file).write_text("old")
    with pytest.raises(RuntimeError):
        write(tmp_path / file)
    assert os.listdir(tmp_path) == [file] and (tmp_path / file).read_text() == "old"


@pytest.mark.parametrize("which", [0, 1])
def test_atomic_write_fails_midway(tmp_path, monkeypatch, which):
    module, name, write, file = writers(tmp_path)[which]
    # a lone surrogate cannot be encoded: the temp file exists and is half written
    monkeypatch.setattr(module, name, lambda *a, **k: "x = 1\n" * 100_000 + "\udc80")
    with pytest.raises(UnicodeEncodeError):
        write(tmp_path / file)
    assert os.listdir(tmp_path) == []
    (tmp_path / file).write_text("old")
    with pytest.raises(UnicodeEncodeError):
        write(tmp_path / file)
    assert os.listdir(tmp_path) == [file] and (tmp_path / file).read_text() == "old"


def test_atomic_write_replace_fails(tmp_path, monkeypatch):
    target = tmp_path / "m.toml"
    target.write_text("old")

    def no_replace(src, dst):
        assert Path(src).read_text()  # the temp file is fully written, then lost
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", no_replace)
    with pytest.raises(OSError, match="disk full"):
        cio.write_model(A4, target)
    with pytest.raises(OSError, match="disk full"):
        cio.write_json({"a": 1}, tmp_path / "r.json")
    assert os.listdir(tmp_path) == ["m.toml"] and target.read_text() == "old"


def test_atomic_write_keeps_mode_of_existing_file(tmp_path):
    target = tmp_path / "m.toml"
    target.write_text("old")
    target.chmod(0o600)
    cio.write_model(A4, target)
    assert target.stat().st_mode & 0o777 == 0o600
    assert_same_model(cio.read_model(target), A4)
