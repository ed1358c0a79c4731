"""Robot files in: URDF chains, any number of joints, names, numbering, one-line errors.

References: MuJoCo's own URDF compiler (``mujoco.MjModel`` on the URDF) for the
forward kinematics, and the thesis' Table 2.1 numbering for n <= 6.
"""

from __future__ import annotations

import re
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from robot_files import FIXTURES, mujoco_from_urdf, mujoco_points, random_joint_positions

from calib.errors import CalibInputError
from calib.io.dh import read_dh
from calib.io.model_toml import model_to_toml, read_model, write_model
from calib.io.robot_tree import SiteRequest
from calib.io.urdf import read_urdf
from calib.kinematics.chain import site_positions, slot_poses
from calib.kinematics.model import RobotModel, parameter_number
from calib.kinematics.transforms import matrix_from_euler_zyx, rot_x, rot_y, rot_z

TOL = 1e-12  # m: both sides are double-precision products of a dozen rotations
N_Q = 25


def _fk_error(model: RobotModel, urdf_text: str, frames, seed: int = 0, base=None) -> float:
    """Largest distance between calib's and MuJoCo's positions of the model's sites.

    MuJoCo's positions are taken in the frame of body ``base`` (default its world).
    """
    rng = np.random.default_rng(seed)
    q = random_joint_positions(model, rng, N_Q)
    mj = mujoco_from_urdf(urdf_text)
    ref = mujoco_points(mj, model.chain.joints, q, frames)
    if base is not None:
        data = mujoco.MjData(mj)
        mujoco.mj_kinematics(mj, data)  # the base does not move with the chain
        ref = (ref - data.body(base).xpos) @ data.body(base).xmat.reshape(3, 3)
    ours = np.stack([site_positions(model, q, s.name) for s in model.sites], axis=1)
    return float(np.abs(ours - ref).max())


def test_urdf_rpy_is_fixed_axis_roll_pitch_yaw_as_mujoco_reads_it(tmp_path):
    rpy = np.array([0.3, -0.7, 1.9])
    text = f"""<robot name="r"><link name="a"/><link name="b"/>
      <joint name="j" type="fixed"><parent link="a"/><child link="b"/>
      <origin xyz="0 0 0" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/></joint></robot>"""
    mj = mujoco_from_urdf(text)
    data = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, data)
    R_mj = data.body("b").xmat.reshape(3, 3)
    R = rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])
    assert np.abs(R - R_mj).max() < 1e-15
    assert np.abs(matrix_from_euler_zyx(rpy[::-1]) - R).max() < 1e-15
    path = tmp_path / "r.urdf"
    path.write_text(text.replace('type="fixed"', 'type="revolute"'))
    model = read_urdf(path)  # axis default x; the rpy lands in S1 with the axis turn
    T = slot_poses(model, np.zeros((1, 1)), 2)[0]
    assert np.abs(T[:3, :3] - R_mj).max() < 1e-15


def test_hand_written_arm_every_axis_kind_matches_mujoco():
    path = FIXTURES / "arm5.urdf"
    sites = [
        SiteRequest("m1", (0.01, 0.02, 0.03)),
        SiteRequest("cam", (0.1, 0.2, 0.3), "camera"),
        SiteRequest("on_l2", (0.1, -0.2, 0.05), "l2"),
        SiteRequest("cover", (0.0, 0.03, 0.0), "l3_cover"),
        SiteRequest("flange_pt", (0.0, 0.0, 0.01), "flange"),
    ]
    model = read_urdf(path, sites=sites)
    assert model.joints == "RRPRR"
    assert model.chain.joints == ("j1", "j2", "j3", "j4", "j5")
    assert (model.chain.base, model.chain.tip) == ("world", "tool0")
    assert [s.link for s in model.sites] == [6, 3, 2, 3, 5]  # flange: rigid on l5
    assert np.all(model.k == 1) and np.all(model.theta0 == 0)
    frames = [("tool0" if s.link is None else s.link, np.array(s.xyz)) for s in sites]
    assert _fk_error(model, path.read_text(), frames) < TOL


def test_ur5_six_joints_thesis_numbers_and_mujoco():
    path = FIXTURES / "ur5_robot.urdf"
    with pytest.raises(CalibInputError, match=r"ur5_robot\.urdf: several chains .*pick one"):
        read_urdf(path)
    sites = [
        SiteRequest("tcp", (0.0, 0.0, 0.1)),
        SiteRequest("w2", (0.01, 0.0, 0.0), "wrist_2_link"),
    ]
    model = read_urdf(path, tip="tool0", sites=sites)
    assert model.joints == "RRRRRR"
    assert model.chain.links[0] == "shoulder_link"
    numbers = [p.number for p in model.parameters]
    assert numbers == list(range(1, 55))  # Table 2.1: 42 shape, 6 theta0, 6 k
    frames = [("tool0", np.array(sites[0].xyz)), ("wrist_2_link", np.array(sites[1].xyz))]
    assert _fk_error(model, path.read_text(), frames, seed=1) < TOL


def test_panda_seven_joints_extension_numbers_and_mujoco():
    path = FIXTURES / "panda.urdf"
    with pytest.raises(CalibInputError, match="panda_leftfinger, panda_rightfinger; pick one"):
        read_urdf(path)
    with pytest.raises(CalibInputError, match=r"<joint name='panda_finger_joint2'>: mimic"):
        read_urdf(path, tip="panda_rightfinger")
    sites = [
        SiteRequest(f"mk{i}", xyz)
        for i, xyz in enumerate([(0.05, 0, 0), (0, 0.05, 0), (0, 0, 0.05)])
    ]
    model = read_urdf(path, tip="panda_hand_tcp", sites=sites)
    assert model.joints == "R" * 7 and model.n_joints == 7
    assert model.parameter("a7").number == 37 and model.parameter("gamma7").number == 42
    assert model.parameter("a8").number == 1001 and model.parameter("gamma8").number == 1006
    assert model.parameter("theta06").number == 48 and model.parameter("theta07").number == 1107
    assert model.parameter("k6").number == 54 and model.parameter("k7").number == 1207
    frames = [("panda_hand_tcp", np.array(s.xyz)) for s in sites]
    assert _fk_error(model, path.read_text(), frames, seed=2) < TOL
    eight = read_urdf(path, tip="panda_leftfinger", sites=sites[:1])
    assert eight.joints == "R" * 7 + "P"


def test_numbering_is_stable_and_unique_up_to_twelve_joints():
    for n in (1, 6, 7, 12):
        model = RobotModel(
            "x",
            "RP" * (n // 2) + "R" * (n % 2),
            np.zeros((n + 1, 6)),
            np.zeros(n),
            np.ones(n),
            poly=np.zeros((n, 2)),
        )
        numbers = [p.number for p in model.parameters]
        assert len(set(numbers)) == len(numbers)
        for p in model.parameters:
            kind, slot = p.kind, p.slot
            if kind == "shape":
                expect = (
                    6 * (slot - 1) + p.component + 1
                    if slot <= 7
                    else 1000 + 6 * (slot - 8) + p.component + 1
                )
            elif kind == "theta0":
                expect = 42 + slot if slot <= 6 else 1100 + slot
            elif kind == "k":
                expect = 48 + slot if slot <= 6 else 1200 + slot
            else:
                expect = (
                    100 + 6 * (p.component - 2) + slot
                    if slot <= 6
                    else 1300 + 12 * (p.component - 2) + slot
                )
            assert (
                p.number
                == expect
                == parameter_number(
                    kind, slot if kind != "shape" else 6 * (slot - 1) + p.component, p.component
                )
            )
    with pytest.raises(ValueError, match="1 to 12 joints"):
        RobotModel("x", "R" * 13, np.zeros((14, 6)), np.zeros(13), np.ones(13))


def test_imported_model_toml_round_trip_is_bit_identical(tmp_path):
    sites = [SiteRequest("mk", (0.01, 0.02, 0.03))]
    skew = tmp_path / "skew.urdf"  # an axis with no short decimal form: (1, 2, 3) / sqrt(14)
    skew.write_text(
        "<robot name='s'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='b'/><axis xyz='1 2 3'/>"
        "<limit lower='-1.1' upper='2.3'/></joint></robot>"
    )
    cases = [
        (FIXTURES / "panda.urdf", "panda_hand_tcp"),
        (FIXTURES / "arm5.urdf", None),
        (skew, None),
    ]
    for path, tip in cases:
        for lu, au in (("m", "rad"), ("mm", "deg"), ("in", "deg")):
            model = read_urdf(path, tip=tip, sites=sites, length_unit=lu, angle_unit=au)
            out = tmp_path / "model.toml"
            write_model(model, out)
            back = read_model(out)
            assert np.array_equal(back.vector(), model.vector())
            assert back.chain.joints == model.chain.joints and back.chain.links == model.chain.links
            assert (back.chain.base, back.chain.tip) == (model.chain.base, model.chain.tip)
            assert np.array_equal(back.chain.axes, model.chain.axes)
            assert np.array_equal(back.chain.lower, model.chain.lower)
            assert np.array_equal(back.chain.upper, model.chain.upper)
            assert model_to_toml(back) == model_to_toml(model)


def test_mobile_manipulator_base_and_tip_pick_one_chain():
    path = FIXTURES / "mobile_two_arms.urdf"
    with pytest.raises(
        CalibInputError, match=r"<joint name='base_planar'>: planar joints are not supported"
    ):
        read_urdf(path, tip="l_tool")
    model = read_urdf(path, base="torso", tip="l_tool", sites=[SiteRequest("t", (0.0, 0.0, 0.0))])
    assert model.joints == "PRRR"
    assert model.chain.joints == ("torso_lift_joint", "l_shoulder", "l_elbow", "l_wrist_joint")
    frames = [("l_tool", np.zeros(3))]
    # MuJoCo cannot hold the planar base joint: give it the arm below the base only
    text = path.read_text().replace('type="planar"', 'type="fixed"')
    assert _fk_error(model, text, frames, seed=3, base="torso") < TOL
    with pytest.raises(CalibInputError, match=r"<joint name='r_wrist_joint'>: mimic"):
        read_urdf(path, base="torso", tip="r_tool")
    with pytest.raises(
        CalibInputError, match=r"not below --base 'l_upper'.*does not lead to the tip"
    ):
        read_urdf(path, base="l_upper", tip="r_tool")
    with pytest.raises(
        CalibInputError, match=r"--site s@r_fore: .*branch that does not lead to the tip"
    ):
        read_urdf(path, base="torso", tip="l_tool", sites=[SiteRequest("s", (0, 0, 0), "r_fore")])
    with pytest.raises(CalibInputError, match="--tip 'hand': no such link"):
        read_urdf(path, base="torso", tip="hand")
    with pytest.raises(CalibInputError, match="--base 'cart': no such link"):
        read_urdf(path, base="cart", tip="l_tool")


AB = "<robot><link name='a'/><link name='b'/>"
PC = "<parent link='a'/><child link='b'/>"


def _ab(joint: str, inner: str = "", end: str = "") -> str:
    """A two-link robot with one joint ``a -> b`` of attributes ``joint``."""
    return f"{AB}<joint {joint}>{PC}{inner}</joint>{end}</robot>"


_GOOD_JOINT = (
    '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>'
)

MALFORMED = [
    ("not xml", "<robot><link name='a'>", r"robot\.urdf:1: not well-formed XML"),
    (
        "neither format",
        "<sdf version='1.6'/>",
        r"robot\.urdf:1: expected a URDF <robot> root element, got <sdf>",
    ),
    ("no links", "<robot name='r'/>", r"robot\.urdf: <robot>: expected <link> elements"),
    ("link without name", "<robot>\n<link/>\n</robot>", r"robot\.urdf:2: <link>: expected a name"),
    (
        "link twice",
        "<robot><link name='a'/>\n<link name='a'/></robot>",
        r"robot\.urdf:2: <link name='a'>: link 'a' is defined twice",
    ),
    (
        "joint type",
        _ab("\nname='j' type='hinge'").replace("<joint \n", "\n<joint "),
        r"robot\.urdf:2: <joint name='j'>: type='hinge': expected one of revolute",
    ),
    (
        "no parent",
        f"{AB}<joint name='j' type='fixed'><child link='b'/></joint></robot>",
        r"<joint name='j'>: expected one <parent link",
    ),
    (
        "undefined link",
        f"<robot><link name='a'/><joint name='j' type='fixed'>{PC}</joint></robot>",
        r"<joint name='j'>: link 'b' is not defined",
    ),
    (
        "bad xyz",
        _ab("name='j' type='fixed'", "\n<origin xyz='0 0'/>"),
        r"robot\.urdf:2: <origin>: xyz='0 0': expected 3 finite numbers",
    ),
    (
        "nan rpy",
        _ab("name='j' type='fixed'", "<origin rpy='0 nan 0'/>"),
        r"<origin>: rpy='0 nan 0': expected 3 finite numbers",
    ),
    (
        "zero axis",
        _ab("name='j' type='revolute'", "<axis xyz='0 0 0'/>"),
        r"<axis>: xyz: expected a nonzero axis",
    ),
    (
        "bad limit",
        _ab("name='j' type='revolute'", "<limit lower='x' upper='1'/>"),
        r"<limit>: lower='x': expected a number",
    ),
    (
        "two parents",
        "<robot><link name='a'/><link name='b'/><link name='c'/>"
        + _GOOD_JOINT
        + "<joint name='k' type='fixed'><parent link='c'/><child link='b'/></joint></robot>",
        r"<joint name='k'>: link 'b' already has parent joint <joint name='j'>",
    ),
    (
        "loop",
        "<robot><link name='a'/><link name='b'/>"
        + _GOOD_JOINT
        + "<joint name='k' type='fixed'><parent link='b'/><child link='a'/></joint></robot>",
        r"loop",
    ),
    (
        "floating",
        _ab("name='j' type='floating'"),
        r"<joint name='j'>: floating joints are not supported",
    ),
    (
        "xacro",
        "<robot xmlns:xacro='http://www.ros.org/wiki/xacro'><link name='a'/>"
        "<xacro:macro name='m'/></robot>",
        r"<xacro:macro name='m'>: xacro macros found",
    ),
    (
        "only fixed",
        _ab("name='j' type='fixed'"),
        r"no movable joint between 'a' and 'b'",
    ),
    (
        "joint twice",
        "<robot><link name='a'/><link name='b'/><link name='c'/>"
        + _GOOD_JOINT
        + "\n<joint name='j' type='fixed'><parent link='b'/><child link='c'/></joint></robot>",
        r"robot\.urdf:2: <joint name='j'>: joint 'j' is defined twice",
    ),
]


@pytest.mark.parametrize("text, pattern", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_urdf_one_line_error_names_file_and_element(tmp_path, text, pattern):
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    with pytest.raises(CalibInputError, match=pattern) as info:
        read_urdf(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_site_on_base_and_duplicate_sites_refused():
    path = FIXTURES / "arm5.urdf"
    with pytest.raises(CalibInputError, match="fixed to the base 'world'"):
        read_urdf(path, sites=[SiteRequest("s", (0, 0, 0), "base_link")])
    with pytest.raises(CalibInputError, match="--site s: the name is given twice"):
        read_urdf(path, sites=[SiteRequest("s", (0, 0, 0)), SiteRequest("s", (1, 0, 0))])
    with pytest.raises(CalibInputError, match="--site l2: the name is already a link"):
        read_urdf(path, sites=[SiteRequest("l2", (0, 0, 0))])


# -- DH tables --------------------------------------------------------------------------


def _dh_matrix(convention: str, a, alpha, d, theta) -> np.ndarray:
    """One DH link transform written out element by element (textbook forms)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    if convention == "dh":  # Rz(theta) Tz(d) Tx(a) Rx(alpha)
        return np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0, sa, ca, d],
                [0, 0, 0, 1],
            ]
        )
    # Craig: Rx(alpha) Tx(a) Rz(theta) Tz(d)
    return np.array(
        [
            [ct, -st, 0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0, 0, 0, 1],
        ]
    )


def _dh_fk(convention, table, q, point) -> np.ndarray:
    """Position of ``point`` in the last DH frame, table rows (type, a, alpha, d, theta) SI."""
    out = []
    for row in q:
        T = np.eye(4)
        for (kind, a, alpha, d, theta), qi in zip(table, row, strict=True):
            T = T @ _dh_matrix(
                convention, a, alpha, d + qi * (kind == "P"), theta + qi * (kind == "R")
            )
        out.append(T[:3, :3] @ point + T[:3, 3])
    return np.array(out)


MM, DEG = 1e-3, np.pi / 180


def test_standard_dh_table_matches_the_textbook_product():
    model = read_dh(FIXTURES / "dh_stanford.toml", sites=[SiteRequest("p", (0.01, 0.02, 0.03))])
    assert model.joints == "RRPRRR" and model.chain.tip == "flange"
    assert model.chain.lower[2] == 300 * MM and model.chain.upper[0] == 170 * DEG
    table = [
        ("R", 0, -90 * DEG, 412 * MM, 0),
        ("R", 0, 90 * DEG, 154 * MM, 0),
        ("P", 20.3 * MM, 0, 0, -90 * DEG),
        ("R", 0, -90 * DEG, 0, 0),
        ("R", 0, 90 * DEG, 0, 0),
        ("R", 0, 0, 263 * MM, 0),
    ]
    q = random_joint_positions(model, np.random.default_rng(4), N_Q)
    ref = _dh_fk("dh", table, q, np.array([0.01, 0.02, 0.03]))
    assert np.abs(site_positions(model, q, "p") - ref).max() < TOL


def test_modified_dh_csv_matches_the_textbook_product_and_sites_on_frames():
    sites = [SiteRequest("p", (0.01, 0.02, 0.03)), SiteRequest("f3", (0.1, 0.0, 0.02), "link3")]
    model = read_dh(FIXTURES / "dh_puma560_modified.csv", sites=sites)
    assert model.name == "PUMA 560" and model.length_unit == "mm" and model.angle_unit == "deg"
    table = [
        ("R", 0, 0, 0, 0),
        ("R", 0, -90 * DEG, 0, 0),
        ("R", 431.8 * MM, 0, 149.09 * MM, 0),
        ("R", 20.32 * MM, -90 * DEG, 433.07 * MM, 0),
        ("R", 0, 90 * DEG, 0, 0),
        ("R", 0, -90 * DEG, 0, 0),
    ]
    q = random_joint_positions(model, np.random.default_rng(5), N_Q)
    assert (
        np.abs(
            site_positions(model, q, "p")
            - _dh_fk("modified", table, q, np.array([0.01, 0.02, 0.03]))
        ).max()
        < TOL
    )
    ref3 = _dh_fk("modified", table[:3], q[:, :3], np.array([0.1, 0.0, 0.02]))
    assert np.abs(site_positions(model, q, "f3") - ref3).max() < TOL


def test_standard_dh_site_on_an_intermediate_frame():
    sites = [SiteRequest("f2", (0.05, -0.02, 0.01), "link2")]
    model = read_dh(FIXTURES / "dh_stanford.toml", sites=sites)
    table = [("R", 0, -90 * DEG, 412 * MM, 0), ("R", 0, 90 * DEG, 154 * MM, 0)]
    q = random_joint_positions(model, np.random.default_rng(6), N_Q)
    ref = _dh_fk("dh", table, q[:, :2], np.array([0.05, -0.02, 0.01]))
    assert np.abs(site_positions(model, q, "f2") - ref).max() < TOL


HEAD = 'format = "calbench-dh/1"\nconvention = "dh"\nlength_unit = "m"\nangle_unit = "rad"\n'
ROW = '[[joint]]\ntype="R"\na=0\nalpha=0\nd=0\ntheta=0\n'
CSV = "# convention = dh\n# length_unit = m\n# angle_unit = rad\n"
DH_BAD = [
    ("toml", HEAD, r"dh\.toml: expected \[\[joint\]\] tables"),
    ("toml", HEAD.replace('"dh"', '"denavit"') + ROW, r"dh\.toml:2: convention: expected 'dh'"),
    (
        "toml",
        HEAD + ROW + "\n" + ROW.replace("alpha=0\n", ""),
        r"dh\.toml:12: \[\[joint\]\] table 2: missing 'alpha'",
    ),
    ("toml", HEAD.replace('"m"', '"ft"') + ROW, r"dh\.toml:3: length_unit: expected one of"),
    ("toml", 'format = "calbench-dh/2"\n', r"dh\.toml:1: expected format = 'calbench-dh/1'"),
    (
        "csv",
        CSV + "type,a,alpha,d,theta\nR,0,0,0,0\nX,0,0,0,0\n",
        r"dh\.csv:6: row 2, type: expected 'R'",
    ),
    (
        "csv",
        CSV + "type,a,alpha,d,theta\nR,0,zero,0,0\n",
        r"dh\.csv:5: row 1, alpha: expected a finite",
    ),
    ("csv", CSV + "type,a,alpha,d,theta,twist\n", r"dh\.csv:4: header: unknown column 'twist'"),
    ("csv", CSV + "type,a,alpha,d,theta\nR,0,0,0\n", r"dh\.csv:5: expected 5 cells, got 4"),
]


@pytest.mark.parametrize("suffix, text, pattern", DH_BAD)
def test_malformed_dh_table_one_line_error(tmp_path, suffix, text, pattern):
    path = tmp_path / f"dh.{suffix}"
    path.write_text(text)
    with pytest.raises(CalibInputError, match=pattern) as info:
        read_dh(path)
    assert "\n" not in str(info.value)


# -- MJCF (MuJoCo's compiler) --------------------------------------------------------------


def _mjcf_error(model: RobotModel, path, frames, seed: int) -> float:
    mj = mujoco.MjModel.from_xml_path(str(path))
    q = random_joint_positions(model, np.random.default_rng(seed), N_Q)
    ref = mujoco_points(mj, model.chain.joints, q, frames)
    ours = np.stack([site_positions(model, q, s.name) for s in model.sites], axis=1)
    return float(np.abs(ours - ref).max())


def test_mjcf_frames_anchors_refs_two_joints_per_body_match_mujoco():
    from bench.robot.mjcf_import import read_mjcf

    path = FIXTURES / "arm6.xml"
    sites = [
        SiteRequest("s1", (0.0, 0.0, 0.1)),
        SiteRequest("s2", (0.01, 0.02, 0.03), "fore"),
        SiteRequest("s3", (0.01, 0.02, 0.03), "upper"),
        SiteRequest("s4", (0.0, 0.01, 0.0), "pedestal"),
    ]
    with pytest.raises(CalibInputError, match="fixed to the base 'world'"):
        read_mjcf(path, tip="hand", sites=sites)
    model = read_mjcf(path, tip="hand", sites=sites[:3])
    assert model.joints == "RRPRRR"
    assert model.chain.links == ("turret", "upper", "fore__j3", "fore", "wrist", "hand")
    assert model.chain.lower[4] == pytest.approx(-np.pi / 2)  # class "wrist", degrees
    frames = [
        ("hand", np.array([0.0, 0, 0.1])),
        ("fore", np.array([0.01, 0.02, 0.03])),
        ("upper", np.array([0.01, 0.02, 0.03])),
    ]
    assert _mjcf_error(model, path, frames, seed=8) < TOL
    with pytest.raises(CalibInputError, match=r"arm6\.xml: <joint name='fb'>: mimic"):
        read_mjcf(path, tip="finger_b")
    with pytest.raises(
        CalibInputError, match=r"<joint name='cam_ball'>: ball joints are not supported"
    ):
        read_mjcf(path, tip="camera_mount")


def test_published_mjcf_panda_without_its_mesh_files():
    from bench.robot.mjcf_import import read_mjcf

    path = FIXTURES / "menagerie_panda_nohand.xml"
    model = read_mjcf(path, sites=[SiteRequest("tcp", (0.0, 0.0, 0.107))])
    assert model.joints == "R" * 7 and model.chain.tip == "link7"
    assert model.chain.lower[3] == -3.0718 and model.chain.upper[5] == 3.7525
    # the reference: the same file with the mesh geoms removed by hand, compiled by MuJoCo
    text = path.read_text()
    text = re.sub(r'<geom mesh="[^"]*" class="collision"/>', "", text)
    text = re.sub(r"<asset>.*?</asset>", "", text, flags=re.S)
    text = text.replace("<compiler ", '<compiler boundmass="0.001" boundinertia="1e-6" ')
    mj = mujoco.MjModel.from_xml_string(text)
    q = random_joint_positions(model, np.random.default_rng(9), N_Q)
    ref = mujoco_points(mj, model.chain.joints, q, [("link7", np.array([0.0, 0.0, 0.107]))])
    assert np.abs(site_positions(model, q, "tcp")[:, None] - ref).max() < TOL


def test_mjcf_import_errors_name_the_file(tmp_path):
    from bench.robot.mjcf_import import read_mjcf

    bad = tmp_path / "bad.xml"
    bad.write_text(
        "<mujoco><worldbody><body name='a'><joint type='hinge' axis='0 0 q'/></body>"
        "</worldbody></mujoco>"
    )
    with pytest.raises(CalibInputError, match=r"bad\.xml: MuJoCo cannot read the MJCF") as info:
        read_mjcf(bad)
    assert "\n" not in str(info.value)
    with pytest.raises(CalibInputError, match=r"missing\.xml: cannot read the file"):
        read_mjcf(tmp_path / "missing.xml")


# -- the command ---------------------------------------------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench", *args], capture_output=True, text=True)


def test_calbench_import_writes_the_model_and_refuses_bad_files_with_exit_2(tmp_path, capsys):
    from bench.cli.main import main

    out = tmp_path / "panda.toml"
    r = _cli(
        "import",
        str(FIXTURES / "panda.urdf"),
        "--out",
        str(out),
        "--tip",
        "panda_hand_tcp",
        "--site",
        "m1=10,0,0",
        "--site",
        "m2=0,10,0@panda_link7",
        "--length-unit",
        "mm",
        "--angle-unit",
        "deg",
    )
    assert r.returncode == 0, r.stderr
    model = read_model(out)
    assert model.n_joints == 7 and model.length_unit == "mm" and model.angle_unit == "deg"
    assert model.site("m1").xyz[0] == pytest.approx(0.01) and model.site("m2").link == 7
    direct = read_urdf(
        FIXTURES / "panda.urdf",
        tip="panda_hand_tcp",
        sites=[
            SiteRequest("m1", (0.01, 0.0, 0.0)),
            SiteRequest("m2", (0.0, 0.01, 0.0), "panda_link7"),
        ],
    )
    q = random_joint_positions(model, np.random.default_rng(1), 5)
    assert np.abs(site_positions(model, q, "m2") - site_positions(direct, q, "m2")).max() < 1e-15
    for args, pattern in [
        ((str(FIXTURES / "README.md"),), "neither URDF"),
        ((str(FIXTURES / "panda.urdf"),), "several chains"),
        ((str(FIXTURES / "panda.urdf"), "--tip", "nowhere"), "--tip 'nowhere': no such link"),
        ((str(FIXTURES / "arm5.urdf"), "--site", "a=1,2"), r"--site 'a=1,2': expected NAME=x,y,z"),
        ((str(FIXTURES / "arm5.urdf"), "--site", "a=1,2,3@ghost"), "--site a@ghost: no such link"),
        (
            (str(FIXTURES / "mobile_two_arms.urdf"), "--tip", "l_tool"),
            "planar joints are not supported",
        ),
        ((str(FIXTURES / "dh_stanford.toml"), "--tip", "flange"), "a DH table names its frames"),
        ((str(tmp_path / "none.urdf"),), "cannot read the file"),
    ]:
        dest = tmp_path / "x.toml"
        capsys.readouterr()
        assert main(["import", *args, "--out", str(dest)]) == 2, args
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and err.startswith("calbench: error: ")
        assert re.search(pattern, err), (pattern, err)
        assert not dest.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


CHAIN_BAD = [
    ("axes = [[0.0, 0.0, 1.0]]", r"\[chain\], axes: expected 2 \[x, y, z\] unit vectors"),
    ("axes = [[0.0, 0.0, 2.0], [0.0, 1.0, 0.0]]", r"\[chain\]: chain axes: expected unit vectors"),
    ('joints = ["j1", 3]', r"\[chain\], joints: expected an array of strings"),
    ('joints = ["j1", "j1"]', r"\[chain\]: chain joints: names must be unique"),
    ('lower = [0.0, "x"]', r"\[chain\], lower\[1\]: expected a finite number"),
    ('colour = "red"', r"unknown key 'colour'; expected keys: base, tip"),
]


@pytest.mark.parametrize("line, pattern", CHAIN_BAD)
def test_malformed_chain_table_one_line_error_with_line(tmp_path, line, pattern):
    model = read_urdf(
        FIXTURES / "mobile_two_arms.urdf",
        base="l_upper",
        tip="l_wrist",
        sites=[SiteRequest("s", (0, 0, 0))],
    )
    lines = model_to_toml(model).splitlines()
    key = line.split("=")[0].strip()
    head = lines.index(next(x for x in lines if x.startswith("[chain]")))
    at = next((i for i, x in enumerate(lines) if i > head and x.startswith(key + " =")), None)
    if at is None:  # a new key: after the table header
        at = head + 1
        lines.insert(at, line)
    else:
        lines[at] = line
    path = tmp_path / "model.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CalibInputError, match=pattern) as info:
        read_model(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    if "chain axes" not in pattern and "must be unique" not in pattern:
        assert info.value.line == at + 1


def test_the_readme_import_example_runs_on_the_ur5(tmp_path, capsys, monkeypatch):
    from pathlib import Path

    from bench.cli.main import main

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    block = readme.split("## Your own robot", 1)[1].split("```", 2)[1]
    command = block.split("calbench calibrate")[0].replace("\\\n", " ").split()
    assert command[:2] == ["calbench", "import"] and command[2] == "ur5.urdf"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur5.urdf").write_text((FIXTURES / "ur5_robot.urdf").read_text())
    assert main(command[1:]) == 0
    model = read_model(tmp_path / "ur5.toml")
    assert model.joints == "RRRRRR" and model.length_unit == "mm"
    assert [s.name for s in model.sites] == ["ball1", "ball2", "cam"]
    assert model.site("cam").link == 5  # wrist_2_link: the fifth joint's link
    capsys.readouterr()
