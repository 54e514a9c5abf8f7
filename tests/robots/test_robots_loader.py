"""The loader on small description files the tests write: base offsets and
rotations, includes, scenes with a table first, joint constructs, continuous
joints, a gripper on the arm, limits from the file and from the caller, and
every refusal as one line naming the file.

Every model is compared with MuJoCo's kinematics of the same file (1e-9), and
the base-offset cases also with positions worked out by hand.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from robots_helpers import fk_errors, set_mujoco_q

import forceskills as fs
from forceskills.cli import main
from forceskills.robots import loader as loader_mod
from forceskills.robots.limits import (
    DEFAULT_A_MAX,
    DEFAULT_A_MAX_PRISMATIC,
    DEFAULT_V_MAX,
    DEFAULT_V_MAX_PRISMATIC,
    parse_limit,
)
from forceskills.robots.loader import load_options

INERTIAL = '<inertial pos="0.02 0.01 0.05" mass="0.8" diaginertia="0.004 0.003 0.002"/>'


def arm_bodies(prefix: str = "", pos: str = "0 0 0", rot: str = 'quat="1 0 0 0"') -> str:
    """A 3-joint arm with a two-finger gripper (slide joints) and a ``tcp`` site."""
    p = prefix
    return f"""
    <body name="{p}base" pos="{pos}" {rot}>
      {INERTIAL}
      <body name="{p}link1" pos="0 0 0.2">
        {INERTIAL}<joint name="{p}j1" axis="0 0 1" range="-2.5 2.5"/>
        <body name="{p}link2" pos="0 0.05 0.1" quat="0.7071068 0.7071068 0 0">
          {INERTIAL}<joint name="{p}j2" axis="0 0 1" range="-2 2"/>
          <body name="{p}link3" pos="0.3 0 0" euler="0 0.3 0">
            {INERTIAL}<joint name="{p}j3" axis="0 1 0" range="-2 2"/>
            <body name="{p}hand" pos="0.25 0 0" quat="0.5 0.5 0.5 0.5">
              {INERTIAL}
              <site name="{p}tcp" pos="0 0 0.1"/>
              <body name="{p}finger_l" pos="0 0.02 0.05">
                {INERTIAL}<joint name="{p}finger_l_joint" type="slide" axis="0 1 0" range="0 0.04"/>
              </body>
              <body name="{p}finger_r" pos="0 -0.02 0.05">
                {INERTIAL}<joint name="{p}finger_r_joint" type="slide" axis="0 -1 0" range="0 0.04"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def assert_matches_mujoco(robot: fs.RobotModel, path: Path, n: int = 20) -> None:
    dp, dr, compared = fk_errors(robot, path, n=n)
    assert compared > 0 and dp < 1e-9 and dr < 1e-9, (dp, dr)


# ----------------------------------------------------------------- base poses
ROT_90Z = ['euler="0 0 90"', 'quat="0.7071067811865476 0 0 0.7071067811865476"', 'axisangle="0 0 1 90"',
           'xyaxes="0 1 0 -1 0 0"']


@pytest.mark.parametrize("rot", ROT_90Z)
def test_top_body_offset_and_rotation_are_kept(tmp_path: Path, rot: str) -> None:
    path = write(tmp_path, "offset.xml", f"""<mujoco><compiler angle="degree"/><worldbody>
      <body name="base" pos="1 0.5 0.8" {rot}>
        {INERTIAL}
        <body name="l1" pos="0 0 0.3">
          <joint name="j1" axis="0 0 1" range="-90 90"/>{INERTIAL}
          <site name="tip" pos="0.4 0 0"/>
        </body>
      </body></worldbody></mujoco>""")
    r = fs.load_robot(path, ee="tip")
    assert r.joint_names == ("j1",)
    T0 = r.frame_pose(np.zeros(1), "tip")
    assert np.allclose(T0[:3, 3], [1.0, 0.9, 1.1], atol=1e-12)  # base + Rz(90) (0.4, 0, 0.3)
    assert np.allclose(T0[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    T = r.frame_pose(np.array([math.radians(30.0)]), "tip")
    c, s = math.cos(math.radians(120.0)), math.sin(math.radians(120.0))
    assert np.allclose(T[:3, 3], [1.0 + 0.4 * c, 0.5 + 0.4 * s, 1.1], atol=1e-12)
    assert_matches_mujoco(r, path)


def test_scene_with_a_table_first_a_free_part_and_a_keyframe(tmp_path: Path) -> None:
    path = write(tmp_path, "scene.xml", f"""<mujoco><compiler angle="radian"/><worldbody>
      <body name="table" pos="0.5 0 0.4"><geom type="box" size="0.6 0.6 0.02"/></body>
      <body name="part" pos="0.5 0.2 0.45"><freejoint name="part_free"/><geom type="box" size="0.01 0.01 0.03"/>
        <site name="part_site"/></body>
      {arm_bodies("a_", pos="-0.2 0.1 0.42", rot='euler="0.1 -0.2 2.5"')}
      </worldbody>
      <keyframe><key name="home" qpos="0.5 0.2 0.45 1 0 0 0 0.1 0.2 0.3 0.01 0.01"/></keyframe></mujoco>""")
    r = fs.load_robot(path, ee="a_tcp")
    assert r.joint_names == ("a_j1", "a_j2", "a_j3")
    assert "part" not in r.frames and "part_site" not in r.frames  # a floating part is not the robot
    assert "table" in r.frames
    assert_matches_mujoco(r, path)
    with pytest.raises(fs.RobotModelError, match="floating body"):
        fs.load_robot(path, ee="part")


def test_include_from_a_subdirectory_with_defaults(tmp_path: Path) -> None:
    write(tmp_path, "parts/arm.xml", f"""<mujoco>
      <compiler angle="radian"/>
      <default><default class="arm"><joint damping="0.5" armature="0.1"/></default></default>
      <worldbody><body name="mount" pos="0.3 -0.4 0.1" euler="0 0 1.2" childclass="arm">
        {arm_bodies(pos="0 0 0.05", rot='euler="0 0.2 0"')}
      </body></worldbody></mujoco>""")
    path = write(tmp_path, "cell.xml", """<mujoco>
      <worldbody><body name="table" pos="0 0 0.5"><geom type="box" size="1 1 0.02"/></body></worldbody>
      <include file="parts/arm.xml"/></mujoco>""")
    r = fs.load_robot(path, ee="tcp")
    assert r.joint_names == ("j1", "j2", "j3")
    assert np.allclose(r.model.armature, 0.1) and np.allclose(r.model.damping, 0.5)
    assert_matches_mujoco(r, path)


def test_two_arms_in_one_scene_are_chosen_by_their_ee(tmp_path: Path) -> None:
    path = write(tmp_path, "duo.xml", f"""<mujoco><compiler angle="radian"/><worldbody>
      {arm_bodies("l_", pos="0 0.3 0", rot='euler="0 0 0.5"')}{arm_bodies("r_", pos="0 -0.3 0", rot='euler="3.14159 0 -0.5"')}
      </worldbody></mujoco>""".replace('name="r_j2" axis="0 0 1" range="-2 2"', 'name="r_j2" axis="0 0 1" range="0.5 2"'))
    for side in ("l_", "r_"):
        r = fs.load_robot(path, ee=f"{side}tcp")
        assert r.joint_names == tuple(f"{side}j{i}" for i in (1, 2, 3))
        assert_matches_mujoco(r, path)
    # the right arm, locked while the left one is controlled, holds r_j2 at 0.5 (zero clipped into its range)
    left = fs.load_robot(path, ee="l_tcp")
    right = fs.load_robot(path, ee="r_tcp")
    assert right.q_min[1] == 0.5
    assert np.allclose(left.frame_pose(left.neutral(), "r_tcp"), right.frame_pose(np.array([0, 0.5, 0]), "r_tcp"),
                       atol=1e-12)
    everything = fs.load_robot(path)  # no ee: every 1-DoF joint
    assert everything.nq == 10


# ------------------------------------------------------------ joint constructs
def test_joint_anchor_ref_several_joints_per_body_frames_and_axes(tmp_path: Path) -> None:
    path = write(tmp_path, "joints.xml", f"""<mujoco><compiler angle="radian"/><worldbody>
      <body name="base" pos="0.1 0.2 0.3" quat="0.9 0.1 -0.3 0.2">{INERTIAL}
        <frame pos="0 0 0.1" euler="0.3 0 0">
          <body name="a" pos="0.1 0 0.2">{INERTIAL}
            <joint name="hinge_off" axis="0.3 -0.5 0.8" pos="0.05 0.02 -0.03" ref="0.4" range="-1 1"/>
            <joint name="slide_ref" type="slide" axis="1 1 0" ref="0.02" range="-0.1 0.1"/>
            <body name="b" pos="0 0.2 0">{INERTIAL}
              <joint name="neg_axis" axis="0 0 -1"/>
              <joint name="second" axis="1 0 0" pos="0 0.1 0" range="-2 2" armature="0.05"/>
              <site name="tool" pos="0.1 0.1 0.1" euler="0.1 0.2 0.3"/>
            </body>
          </body>
        </frame>
      </body></worldbody></mujoco>""")
    r = fs.load_robot(path, ee="tool")
    assert r.joint_names == ("hinge_off", "slide_ref", "neg_axis", "second")
    assert bool(r.unbounded[2]) and not r.unbounded[[0, 1, 3]].any()
    assert_matches_mujoco(r, path)
    # the dynamics are MuJoCo's too: M(q) (armature included) and g(q)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = r.random_configuration(rng)
        set_mujoco_q(m, d, r, q)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        assert np.abs(r.mass_matrix(q) - M).max() < 1e-12
        assert np.abs(r.gravity(q) - d.qfrc_bias).max() < 1e-12


def test_gripper_on_the_arm_is_not_controlled_unless_named(tmp_path: Path) -> None:
    path = write(tmp_path, "arm.xml", f"<mujoco><compiler angle='radian'/><worldbody>{arm_bodies()}</worldbody></mujoco>")
    r = fs.load_robot(path, ee="tcp")
    assert r.joint_names == ("j1", "j2", "j3")
    assert_matches_mujoco(r, path)
    with_finger = fs.load_robot(path, joints=["j1", "j2", "j3", "finger_l_joint"], ee="tcp")
    assert with_finger.joint_names == ("j1", "j2", "j3", "finger_l_joint")
    assert with_finger.groups["arm"].tcp == "tcp"
    assert with_finger.v_max[3] == DEFAULT_V_MAX_PRISMATIC and with_finger.a_max[3] == DEFAULT_A_MAX_PRISMATIC
    assert_matches_mujoco(with_finger, path)
    with pytest.raises(fs.RobotModelError, match="none of the selected joints moves ee frame 'tcp'"):
        fs.load_robot(path, joints=["finger_r_joint"], ee="tcp")


def test_shipped_yumi_by_ee_is_its_arm() -> None:
    right = fs.load_robot("yumi", joints="right")
    by_ee = fs.load_robot("yumi", ee="tcp_right")
    assert by_ee.joint_names == right.joint_names
    assert by_ee.groups["right"].tcp == "tcp_right"
    assert np.array_equal(by_ee.v_max, right.v_max) and np.array_equal(by_ee.a_max, right.a_max)
    assert np.all(np.isinf(by_ee.tau_max))  # ABB publishes no joint torques


def test_shipped_yumi_reader_and_the_mujoco_tree_agree() -> None:
    """The shipped YuMi keeps Pinocchio's reading of its file (its published
    figures were computed with it); the MuJoCo tree gives the same model."""
    shipped = fs.load_robot("yumi")
    tree = fs.load_robot(loader_mod.DATA_DIR / "yumi.xml", joints=list(shipped.joint_names))
    assert tree.joint_names == shipped.joint_names and tree.frames == shipped.frames
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = shipped.random_configuration(rng)
        for f in shipped.frames:
            assert np.abs(tree.frame_pose(q, f) - shipped.frame_pose(q, f)).max() < 1e-14
        assert np.abs(tree.mass_matrix(q) - shipped.mass_matrix(q)).max() < 1e-14
        assert np.abs(tree.gravity(q) - shipped.gravity(q)).max() < 1e-12


# --------------------------------------------------------------------- URDF
URDF = """<?xml version="1.0"?>
<robot name="written">
  <link name="world"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0.4 -0.2 0.7" rpy="3.14159265 0 1.2"/></joint>
  <link name="base"><inertial><mass value="2"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.3"/><axis xyz="0 0 1"/><limit effort="40" velocity="1.5"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.1" rpy="1.5707963 0 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-2" upper="2" effort="30" velocity="2.5"/></joint>
  <link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.015" izz="0.01" ixy="0.001" ixz="0" iyz="0"/></inertial></link>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="0.2 -0.4 0.1"/><axis xyz="1 0 0"/></joint>
  <link name="l3"><inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0 0 0.12" rpy="0 1.5707963 0"/></joint>
  <link name="tool"/>
  <joint name="finger" type="prismatic"><parent link="l3"/><child link="finger_link"/>
    <origin xyz="0 0.02 0.1"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.1"/></joint>
  <link name="finger_link"><inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""


def test_written_urdf_continuous_joints_offsets_and_limits(tmp_path: Path) -> None:
    path = write(tmp_path, "written.urdf", URDF)
    r = fs.load_robot(path, ee="tool")
    assert r.joint_names == ("j1", "j2", "j3")
    assert list(r.unbounded) == [True, False, True]
    assert r.q_min[1] == -2.0 and r.q_max[1] == 2.0
    assert list(r.v_max) == [1.5, 2.5, DEFAULT_V_MAX] and list(r.tau_max) == [40.0, 30.0, math.inf]
    assert r.limit_sources["v_max"] == ("file", "file", "default")
    assert_matches_mujoco(r, path)
    q = r.random_configuration(np.random.default_rng(0))
    assert np.all(np.abs(q[r.unbounded]) <= math.pi)
    # j3 locked (it is continuous): the tool frame keeps a proper rotation
    locked = fs.load_robot(path, joints=["j1", "j2"])
    R = locked.frame_pose(locked.neutral(), "tool")[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert_matches_mujoco(locked, path)
    every = fs.load_robot(path)  # no ee: every movable joint, the finger included
    assert every.joint_names == ("j1", "j2", "j3", "finger") and every.v_max[3] == 0.1


def test_urdf_equal_limits_read_as_unbounded_like_mujoco(tmp_path: Path) -> None:
    text = URDF.replace('<limit lower="-2" upper="2" effort="30" velocity="2.5"/>',
                        '<limit effort="30" velocity="2.5"/>')
    path = write(tmp_path, "nolimits.urdf", text)
    r = fs.load_robot(path, ee="tool")
    assert bool(r.unbounded[1]) and "j2 unbounded" in r.limit_notes
    assert_matches_mujoco(r, path)


# -------------------------------------------------- random trees, both formats
def _quat(a: float, b: float, c: float) -> np.ndarray:
    return pin.Quaternion(pin.rpy.rpyToMatrix(a, b, c)).coeffs()[[3, 0, 1, 2]]


angle = st.floats(-math.pi, math.pi, allow_nan=False)
coord = st.floats(-0.5, 0.5, allow_nan=False)
link = st.tuples(coord, coord, coord, angle, angle, angle,  # body pose
                 st.sampled_from(["hinge", "slide"]),
                 st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
                     lambda a: sum(x * x for x in a) > 0.1),
                 st.tuples(coord, coord, coord),  # joint anchor
                 st.floats(-0.5, 0.5),  # ref
                 st.booleans())  # limited


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(links=st.lists(link, min_size=1, max_size=5), base=st.tuples(coord, coord, coord, angle, angle, angle))
def test_random_mjcf_chains_match_mujoco(tmp_path: Path, links: list, base: tuple) -> None:
    xml = ['<mujoco><compiler angle="radian"/><worldbody><body name="floor" pos="0 0 -1"/>']
    q = _quat(*base[3:])
    xml.append(f'<body name="base" pos="{base[0]} {base[1]} {base[2]}" quat="{q[0]} {q[1]} {q[2]} {q[3]}">')
    for i, (x, y, z, a, b, c, kind, axis, anchor, ref, limited) in enumerate(links):
        qq = _quat(a, b, c)
        rng = 'range="-1 1"' if limited else ""
        xml.append(f'<body name="b{i}" pos="{x} {y} {z}" quat="{qq[0]} {qq[1]} {qq[2]} {qq[3]}">{INERTIAL}'
                   f'<joint name="j{i}" type="{kind}" axis="{axis[0]} {axis[1]} {axis[2]}" '
                   f'pos="{anchor[0]} {anchor[1]} {anchor[2]}" ref="{ref}" {rng}/>')
    xml.append('<site name="tip" pos="0.1 0.2 0.3" euler="0.3 0.2 0.1"/>')
    xml.append("</body>" * (len(links) + 1) + "</worldbody></mujoco>")
    path = write(tmp_path, "random.xml", "".join(xml))
    r = fs.load_robot(path, ee="tip")
    assert r.nq == len(links)
    assert_matches_mujoco(r, path, n=5)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(links=st.lists(link, min_size=1, max_size=5))
def test_random_urdf_chains_match_mujoco(tmp_path: Path, links: list) -> None:
    inertial = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
                "</inertial>")
    xml = [f'<robot name="r"><link name="l0">{inertial}</link>']
    for i, (x, y, z, a, b, c, kind, axis, _anchor, _ref, limited) in enumerate(links):
        jtype = ("revolute" if limited else "continuous") if kind == "hinge" else "prismatic"
        lim = '<limit lower="-1" upper="1" effort="10" velocity="1"/>' if jtype != "continuous" else ""
        xml.append(f'<joint name="j{i}" type="{jtype}"><parent link="l{i}"/><child link="l{i + 1}"/>'
                   f'<origin xyz="{x} {y} {z}" rpy="{a} {b} {c}"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{lim}'
                   f'</joint><link name="l{i + 1}">{inertial}</link>')
    xml.append("</robot>")
    path = write(tmp_path, "random.urdf", "".join(xml))
    r = fs.load_robot(path, ee=f"l{len(links)}")
    assert r.nq == len(links)
    assert_matches_mujoco(r, path, n=5)


# ------------------------------------------------------------------- limits
LIMITS_XML = f"""<mujoco><compiler angle="radian"/><worldbody><body name="base">{INERTIAL}
  <body name="a">{INERTIAL}<joint name="motor_j" axis="0 0 1" range="-1 1"/>
  <body name="b" pos="0.2 0 0">{INERTIAL}<joint name="servo_j" axis="0 1 0" range="-1 1"/>
  <body name="c" pos="0.2 0 0">{INERTIAL}<joint name="vel_j" axis="0 1 0" range="-1 1"/>
  <body name="d" pos="0.2 0 0">{INERTIAL}<joint name="frc_j" axis="1 0 0" range="-1 1" actuatorfrcrange="-7 9"/>
  <body name="e" pos="0.2 0 0">{INERTIAL}<joint name="bare_j" axis="1 0 0" range="-1 1"/>
  <site name="tip"/></body></body></body></body></body></body></worldbody>
  <actuator>
    <motor joint="motor_j" gear="50" ctrlrange="-2 3"/>
    <position joint="servo_j" kp="100" ctrlrange="-1 1" forcerange="-30 30"/>
    <velocity joint="vel_j" kv="10" gear="2" ctrlrange="-3 3"/>
    <motor joint="frc_j" ctrlrange="-20 20"/>
    <position joint="bare_j" kp="100" ctrlrange="-1 1"/>
  </actuator></mujoco>"""


def test_mjcf_limits_from_actuators_and_joints(tmp_path: Path) -> None:
    path = write(tmp_path, "limits.xml", LIMITS_XML)
    r = fs.load_robot(path, ee="tip")
    assert r.joint_names == ("motor_j", "servo_j", "vel_j", "frc_j", "bare_j")
    # motor: gear 50 x ctrl 2 (the bound both ways); position servo: its forcerange; velocity servo: no
    # effort, speed 3 / gear 2; joint actuatorfrcrange under the motor's 20; nothing for the bare servo
    assert list(r.tau_max) == [100.0, 30.0, math.inf, 7.0, math.inf]
    assert list(r.v_max) == [DEFAULT_V_MAX, DEFAULT_V_MAX, 1.5, DEFAULT_V_MAX, DEFAULT_V_MAX]
    assert list(r.a_max) == [DEFAULT_A_MAX] * 5
    assert r.limit_sources["tau_max"] == ("file", "file", "default", "file", "default")


def test_limits_from_the_caller_override_and_scale(tmp_path: Path) -> None:
    path = write(tmp_path, "limits.xml", LIMITS_XML)
    r = fs.load_robot(path, ee="tip", v_max=1.0, a_max=[1, 2, 3, 4, 5], tau_max={"bare_j": 11.0},
                      v_scale=0.5, a_scale=0.25)
    assert list(r.v_max) == [0.5] * 5
    assert list(r.a_max) == [0.25, 0.5, 0.75, 1.0, 1.25]
    assert r.tau_max[4] == 11.0 and r.tau_max[0] == 100.0
    assert r.limit_sources["v_max"] == ("set",) * 5 and r.limit_sources["tau_max"][4] == "set"
    assert "x 0.5" in r.limit_notes and "x 0.25" in r.limit_notes
    yumi = fs.load_robot("yumi", joints="right", v_scale=0.5)
    assert np.allclose(yumi.v_max, fs.load_robot("yumi", joints="right").v_max * 0.5)
    for kwargs, needle in [
        ({"v_max": [1.0, 2.0]}, "2 values for 5 controlled joints"),
        ({"a_max": {"nope": 1.0}}, "names joint.s. nope that are not controlled"),
        ({"tau_max": -1.0}, "must be positive and finite"),
        ({"v_max": math.inf}, "must be positive and finite"),
        ({"v_scale": 1.5}, "v_scale must be in \\(0, 1\\]"),
        ({"a_scale": 0.0}, "a_scale must be in \\(0, 1\\]"),
    ]:
        with pytest.raises(fs.RobotModelError, match=needle):
            fs.load_robot(path, ee="tip", **kwargs)


def test_limit_and_option_texts() -> None:
    assert parse_limit("v_max", "1.5") == 1.5
    assert parse_limit("v_max", "1, 2,3") == [1.0, 2.0, 3.0]
    assert parse_limit("v_max", "j1:1.5,j2:2") == {"j1": 1.5, "j2": 2.0}
    for bad in ("", "fast", "j1:", "1,x"):
        with pytest.raises(fs.RobotModelError, match="v_max: expected"):
            parse_limit("v_max", bad)
    opts = load_options({"ee": "tcp", "joints": "j1,j2", "v_scale": "0.5", "check": "false", "tau_max": "3"})
    assert opts == {"ee": "tcp", "joints": ["j1", "j2"], "v_scale": 0.5, "check": False, "tau_max": 3.0}
    with pytest.raises(fs.RobotModelError, match="no robot key 'speed'; valid keys: ee, joints"):
        load_options({"speed": "1"})


@settings(max_examples=200, deadline=None)
@given(values=st.lists(st.floats(1e-6, 1e6), min_size=1, max_size=8), names=st.booleans())
def test_limit_texts_round_trip(values: list, names: bool) -> None:
    if names:
        text = ",".join(f"j{i}:{v!r}" for i, v in enumerate(values))
        assert parse_limit("a_max", text) == {f"j{i}": v for i, v in enumerate(values)}
    else:
        got = parse_limit("a_max", ",".join(repr(v) for v in values))
        assert got == (values[0] if len(values) == 1 else values)


@settings(max_examples=300, deadline=None)
@given(key=st.sampled_from(["ee", "joints", "v_max", "a_max", "tau_max", "v_scale", "a_scale", "check", "x"]),
       text=st.text(max_size=30))
def test_any_option_text_parses_or_is_refused_cleanly(key: str, text: str) -> None:
    try:
        load_options({key: text})
    except fs.RobotModelError as exc:
        assert "\n" not in str(exc)


# ----------------------------------------------------------------- refusals
def test_refusals_name_the_file_the_element_and_what_to_do(tmp_path: Path) -> None:
    arm = write(tmp_path, "arm.xml", f"<mujoco><compiler angle='radian'/><worldbody>{arm_bodies()}</worldbody></mujoco>")
    ball = write(tmp_path, "ball.xml", f"""<mujoco><compiler angle="radian"/><worldbody><body name="b">{INERTIAL}
        <joint name="shoulder" type="ball"/><body name="c" pos="0.3 0 0">{INERTIAL}<joint name="elbow"/>
        <site name="tip"/></body></body></worldbody></mujoco>""")
    cases = [
        (write(tmp_path, "inc.xml", '<mujoco><include file="missing.xml"/></mujoco>'), {}, "missing.xml"),
        (arm, {"ee": "nope"}, "no frame 'nope' to use as ee; frames \\(bodies and sites\\): base, finger_l"),
        (arm, {"ee": "base"}, "frame 'base' is fixed to the world: no joint moves it"),
        (ball, {"ee": "tip"}, "passes through joint 'shoulder' \\(Spherical, 3 DoF\\)"),
        (ball, {"joints": ["shoulder", "elbow"]}, "joint 'shoulder' is Spherical \\(3 DoF\\)"),
        (write(tmp_path, "bad.urdf", URDF.replace('lower="-2" upper="2"', 'lower="2" upper="-2"')), {"ee": "tool"},
         "joint 'j2' has lower limit 2 above its upper limit -2"),
        (write(tmp_path, "noname.urdf", URDF.replace('<robot name="written">', "<robot>")), {},
         "has no name attribute"),
        (write(tmp_path, "xacro.urdf", '<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro">'
               '<xacro:include filename="arm.xacro"/></robot>'), {}, "an unexpanded xacro file .element <xacro:include>"),
        (write(tmp_path, "cut.urdf", URDF[:400]), {}, "not well-formed XML"),
        (write(tmp_path, "sdf.urdf", "<sdf/>"), {}, "the root element is <sdf>, not <robot>"),
    ]
    for path, kwargs, needle in cases:
        with pytest.raises(fs.RobotModelError, match=needle) as err:
            fs.load_robot(path, **kwargs)
        msg = str(err.value)
        assert "\n" not in msg and msg.startswith(f"cannot load '{path}'"), msg
    assert fs.load_robot(ball, joints=["elbow"]).nq == 1  # the ball joint locked at its neutral


def test_the_check_refuses_a_model_that_disagrees_with_mujoco(tmp_path: Path, monkeypatch) -> None:
    path = write(tmp_path, "arm.xml", f"<mujoco><compiler angle='radian'/><worldbody>{arm_bodies()}</worldbody></mujoco>")
    real = loader_mod.pinocchio_from_mujoco

    def shifted(m: mujoco.MjModel):
        tree = real(m)
        jid = tree.model.getJointId("j3")
        tree.model.jointPlacements[jid] = tree.model.jointPlacements[jid] * pin.SE3(np.eye(3), np.array([0, 0, 1e-6]))
        return tree

    monkeypatch.setattr(loader_mod, "pinocchio_from_mujoco", shifted)
    with pytest.raises(fs.RobotModelError, match="disagree on frame 'link3' by [0-9.e-]+ m"):
        fs.load_robot(path, ee="tcp")
    assert fs.load_robot(path, ee="tcp", check=False).nq == 3
    # a URDF whose MuJoCo import differs (a joint origin moved 1 mm)
    urdf = write(tmp_path, "written.urdf", URDF)
    other = write(tmp_path, "other.urdf", URDF.replace('xyz="0.3 0 0"', 'xyz="0.301 0 0"'))
    real_import = loader_mod.mujoco_kinematics_of_urdf
    monkeypatch.setattr(loader_mod, "mujoco_kinematics_of_urdf", lambda p: real_import(other))
    with pytest.raises(fs.RobotModelError, match="disagree on frame 'l3'"):
        fs.load_robot(urdf, ee="tool")


# ---------------------------------------------------------------------- CLI
def test_cli_loads_a_file_with_settings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, "limits.xml", LIMITS_XML)
    assert main(["robots", str(path), "--set", "ee=tip", "--set", "v_max=motor_j:1.0", "--set", "a_scale=0.5"]) == 0
    out = capsys.readouterr().out
    assert "(MJCF)  (5 controlled joints)" in out and "group 'arm': 5 joints, TCP frame 'tip'" in out
    line = next(x for x in out.splitlines() if x.strip().startswith("motor_j"))
    assert f"{math.degrees(1.0):.1f}" in line and f"{math.degrees(DEFAULT_A_MAX * 0.5):.1f}" in line
    assert line.split()[-1] == "100"
    assert main(["robots", str(path)]) == 0
    assert "end-effector candidates (--set ee=FRAME): tip" in capsys.readouterr().out
    for argv, needle in [
        (["robots", str(path), "--set", "speed=1"], "no robot key 'speed'"),
        (["robots", "--set", "ee=tip"], "--set applies to one robot"),
        (["robots", str(path), "--set", "ee"], "--set expects KEY=VALUE"),
        (["robots", str(path), "--set", "ee=nope"], "no frame 'nope'"),
        (["robots", str(path), "--set", "v_scale=0.5", "--set", "v_scale=0.9"], "--set v_scale given twice"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err
