"""Robot files in: URDF chains, any number of joints, names, numbering, one-line errors.

References: MuJoCo's own URDF compiler (``mujoco.MjModel`` on the URDF) for the
forward kinematics, and the thesis' Table 2.1 numbering for n <= 6.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from robot_files import FIXTURES, mujoco_from_urdf, mujoco_points, random_joint_positions

from calib.errors import CalibInputError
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
    for path, tip in [(FIXTURES / "panda.urdf", "panda_hand_tcp"), (FIXTURES / "arm5.urdf", None)]:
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
