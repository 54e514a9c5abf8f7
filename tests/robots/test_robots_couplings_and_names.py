"""Files the loader must not read into a wrong model: joints the file couples
(a URDF ``<mimic>``, MJCF equalities), a joint list in another order than the
file's, a reader chosen by the suffix rather than the root element, gravity
disabled in the file, made-up frame names that clash with the file's own,
floating bases, and urdfdom's reasons for refusing a URDF.

Each case either loads the model MuJoCo has (compared at 1e-9) or is refused
in one line naming the file and what to do.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from robots_helpers import fk_errors

import forceskills as fs
from forceskills.robots.loader import example_robot_data

INERTIA = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'


def _urdf(extra_joint: str = "", name: str = "mimic") -> str:
    """A 3-joint arm, j3 optionally mimicking j2 (``extra_joint`` goes into j3)."""
    return f"""<?xml version="1.0"?>
<robot name="{name}">
  <link name="world"/>
  <joint name="fix" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="base">{INERTIA}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="40" velocity="1.5"/></joint>
  <link name="l1">{INERTIA}</link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="30" velocity="2.5"/></joint>
  <link name="l2">{INERTIA}</link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="3"/>{extra_joint}</joint>
  <link name="l3">{INERTIA}</link>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.2 0 0"/></joint>
  <link name="tool"/>
</robot>
"""


MIMIC = '<mimic joint="j2" multiplier="-1" offset="0.2"/>'


def _mjcf(extra: str = "", body3: str = "b3", option: str = "") -> str:
    g = '<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>'
    return f"""<mujoco model="coupled">{option}<worldbody>
  <body name="b1" pos="0 0 0.1"><joint name="c1" axis="0 0 1" range="-2 2"/>{g}
    <body name="b2" pos="0 0 0.3"><joint name="c2" axis="0 1 0" range="-2 2"/>{g}
      <body name="{body3}" pos="0.3 0 0"><joint name="c3" axis="0 1 0" range="-2 2"/>{g}
        <site name="tip" pos="0.3 0 0"/></body></body></body>
  </worldbody>{extra}</mujoco>"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _refused(path: Path, needle: str, **kwargs: object) -> str:
    with pytest.raises(fs.RobotModelError, match=needle) as err:
        fs.load_robot(path, **kwargs)  # type: ignore[arg-type]
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg, msg
    return msg


# ------------------------------------------------------------------ couplings
def test_a_mimic_joint_on_the_chain_is_refused_and_left_out_of_the_default(tmp_path: Path) -> None:
    path = _write(tmp_path, "mimic.urdf", _urdf(MIMIC))
    msg = _refused(path, "joint 'j2' is mimicked by 'j3' \\(multiplier -1, offset 0.2, URDF <mimic>\\)", ee="tool")
    assert "choose an ee or joints without it" in msg
    _refused(path, "joint 'j3' mimics 'j2'", joints=["j1", "j3"])
    default = fs.load_robot(path)
    assert default.joint_names == ("j1",) and "left out: j2, j3" in default.limit_notes
    # without the mimic the same chain loads, all three joints controlled
    plain = fs.load_robot(_write(tmp_path, "plain.urdf", _urdf()), ee="tool")
    assert plain.joint_names == ("j1", "j2", "j3")


def test_the_panda_urdf_fingers_are_coupled() -> None:
    path = example_robot_data("panda_description/urdf/panda.urdf")
    _refused(path, "joint 'panda_finger_joint2' mimics 'panda_finger_joint1'", ee="panda_rightfinger")
    default = fs.load_robot(path)
    assert default.nq == 7 and "left out: panda_finger_joint1, panda_finger_joint2" in default.limit_notes
    assert fs.load_robot(path, ee="panda_hand").nq == 7


@pytest.mark.parametrize(
    ("extra", "how"),
    [
        ('<equality><joint joint1="c3" joint2="c2" polycoef="0 -1 0 0 0"/></equality>', "<joint>"),
        ('<equality><joint name="lock" joint1="c3"/></equality>', "equality 'lock' \\(<joint>\\)"),
        ('<tendon><fixed name="t"><joint joint="c2" coef="1"/><joint joint="c3" coef="1"/></fixed></tendon>'
         '<equality><tendon tendon1="t"/></equality>', "<tendon>"),
        ('<equality><connect body1="b3" body2="world" anchor="0.3 0 0"/></equality>', "<connect>"),
    ],
)
def test_an_mjcf_equality_couples_its_joints(tmp_path: Path, extra: str, how: str) -> None:
    path = _write(tmp_path, "coupled.xml", _mjcf(extra))
    _refused(path, f"joint 'c[123]' (coupled by|in a closed loop by) .*{how}.*coupled joint cannot be one", ee="tip")
    if "connect" in extra:  # the loop through the world holds every joint
        _refused(path, "no joint to control \\(the file has no 1-DoF joint not coupled to another\\)")
        return
    default = fs.load_robot(path)
    kept = ("c1", "c2") if "lock" in extra else ("c1",)
    assert default.joint_names == kept
    assert f"left out: {'c3' if 'lock' in extra else 'c2, c3'} (" in default.limit_notes


@pytest.mark.parametrize("extra", [
    # a part welded to the hand (its free joint on the loop) follows the arm
    '<worldbody><body name="part" pos="0.6 0 0.4"><freejoint/><geom size="0.02"/></body></worldbody>'
    '<equality><weld body1="part" body2="b3"/></equality>',
    # a mocap body drives the hand from outside
    '<worldbody><body name="target" mocap="true" pos="0.6 0 0.4"/></worldbody>'
    '<equality><weld body1="target" body2="b3"/></equality>',
])
def test_a_weld_to_a_part_or_a_mocap_body_couples_no_joint(tmp_path: Path, extra: str) -> None:
    path = _write(tmp_path, "held.xml", _mjcf(extra))
    r = fs.load_robot(path, ee="tip")
    assert r.joint_names == ("c1", "c2", "c3") and "left out" not in r.limit_notes


def test_an_inactive_equality_couples_nothing(tmp_path: Path) -> None:
    path = _write(tmp_path, "inactive.xml", _mjcf('<equality><joint joint1="c3" joint2="c2" active="false"/>'
                                                  "</equality>"))
    r = fs.load_robot(path, ee="tip")
    assert r.joint_names == ("c1", "c2", "c3") and "left out" not in r.limit_notes


# ----------------------------------------------------------------- joint order
def test_a_joint_list_out_of_the_files_order_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "plain.urdf", _urdf())
    with pytest.raises(fs.RobotModelError, match="in the file's order.*list them as j1,j3") as err:
        fs.load_robot(path, joints=["j3", "j1"], v_max=[0.1, 3.0])
    assert "\n" not in str(err.value)
    r = fs.load_robot(path, joints=["j1", "j3"], v_max=[0.1, 3.0])
    assert r.joint_names == ("j1", "j3") and list(r.v_max) == [0.1, 3.0]


def test_an_empty_joint_list_is_refused() -> None:
    with pytest.raises(fs.RobotModelError, match="the joint selection is empty"):
        fs.load_robot("panda", joints=[])


# ------------------------------------------------------ reader by root element
def test_a_urdf_named_xml_or_in_capitals_is_read_as_a_urdf(tmp_path: Path) -> None:
    reference = fs.load_robot(_write(tmp_path, "arm.urdf", _urdf()), ee="tool")
    for name in ("arm_as.xml", "ARM.URDF"):
        r = fs.load_robot(_write(tmp_path, name, _urdf()), ee="tool")  # the check at load runs on both
        assert r.urdf_path is not None and r.mjcf_path is None
        assert list(r.v_max) == list(reference.v_max) == [1.5, 2.5, 3.0]  # the URDF's velocity limits
        q = np.array([0.3, -0.4, 0.5])
        assert np.allclose(r.frame_pose(q, "tool"), reference.frame_pose(q, "tool"), atol=1e-15)


def test_an_mjcf_named_in_capitals_loads(tmp_path: Path) -> None:
    path = _write(tmp_path, "ARM.MJCF", _mjcf())
    r = fs.load_robot(path, ee="tip")
    assert r.mjcf_path == path and r.nq == 3


# --------------------------------------------------------------------- gravity
def test_gravity_disabled_in_the_file_is_zero(tmp_path: Path) -> None:
    path = _write(tmp_path, "nograv.xml", _mjcf(option='<option gravity="0 0 -3"><flag gravity="disable"/></option>'))
    r = fs.load_robot(path, ee="tip")
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    d.qpos[:] = [0.2, -0.5, 0.7]
    mujoco.mj_forward(m, d)
    assert np.allclose(d.qfrc_bias, 0.0) and np.allclose(r.gravity(d.qpos.copy()), 0.0)
    on = fs.load_robot(_write(tmp_path, "grav.xml", _mjcf(option='<option gravity="0 0 -3"/>')), ee="tip")
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "grav.xml"))
    d = mujoco.MjData(m)
    d.qpos[:] = [0.2, -0.5, 0.7]
    mujoco.mj_forward(m, d)
    assert np.abs(d.qfrc_bias).max() > 0.1
    assert np.allclose(on.gravity(d.qpos.copy()), d.qfrc_bias, atol=1e-12)


# ------------------------------------------------------------------ frame names
def test_made_up_names_do_not_take_the_files_own(tmp_path: Path) -> None:
    """An unnamed body is not given the name another body has in the file: the
    check compares the right bodies, and ``ee`` names the file's body."""
    text = """<mujoco><worldbody>
      <body pos="0 0 0.1"><joint name="o1" axis="0 0 1"/><geom size="0.03"/>
        <body name="body1" pos="0 0 0.3"><joint name="o2" axis="0 1 0"/><geom size="0.03"/>
          <body pos="0.3 0 0"><joint axis="0 1 0"/><geom size="0.03"/><site pos="0.3 0 0"/></body>
        </body></body></worldbody></mujoco>"""
    path = _write(tmp_path, "unnamed.xml", text)
    r = fs.load_robot(path, ee="body1")  # refused before: 'disagree on frame body1 by 0.3 m'
    assert r.joint_names == ("o1", "o2")
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    d.qpos[:2] = [0.4, -0.3]
    mujoco.mj_kinematics(m, d)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body1")
    assert np.allclose(r.frame_pose(np.array([0.4, -0.3]), "body1")[:3, 3], d.xpos[bid], atol=1e-12)
    every = fs.load_robot(path)
    dp, dr, compared = fk_errors(every, path, n=5)
    assert compared > 0 and dp < 1e-9 and dr < 1e-9


def test_a_name_a_body_and_a_site_share_is_not_an_ee(tmp_path: Path) -> None:
    path = _write(tmp_path, "dupe.xml", _mjcf().replace('<site name="tip"', '<site name="b3"'))
    _refused(path, "'b3' names both a body and a site of the file", ee="b3")
    assert fs.load_robot(path, ee="b2").nq == 2


# ------------------------------------------------------------- floating bases
def test_a_floating_base_is_named_in_every_refusal(tmp_path: Path) -> None:
    text = """<mujoco><worldbody><body name="base" pos="0 0 1"><freejoint name="root"/><geom size="0.1"/>
      <body name="arm1"><joint name="a1" axis="0 0 1"/><geom size="0.03"/>
        <body name="hand" pos="0.3 0 0"><joint name="a2" axis="0 1 0"/><geom size="0.03"/></body>
      </body></body></worldbody></mujoco>"""
    path = _write(tmp_path, "floating.xml", text)
    _refused(path, "frame 'hand' is on a floating body \\(free joint 'root'\\)", ee="hand")
    with pytest.raises(fs.RobotModelError, match="no joint.*a1, a2 \\(a1, a2 under free joint root"):
        fs.load_robot(path, joints=["a1", "a2"])
    _refused(path, "no joint to control .*the subtrees of free joints \\(root\\) are left out")


# ---------------------------------------------------------------- URDF errors
def test_urdfdoms_reason_is_in_the_one_line_and_nothing_is_printed(tmp_path: Path,
                                                                   capfd: pytest.CaptureFixture[str]) -> None:
    bad = _write(tmp_path, "badtype.urdf", _urdf().replace('name="j2" type="revolute"', 'name="j2" type="weird"'))
    _refused(bad, "Pinocchio cannot read the URDF: Joint \\[j2\\] has no known type \\[weird\\]")
    assert capfd.readouterr().err == ""
    negative = _write(tmp_path, "negative.urdf", _urdf().replace('effort="30"', 'effort="-30"'))
    _refused(negative, "joint 'j2' has a negative <limit effort=\"-30\">")


def test_a_joint_spring_is_named_in_the_notes(tmp_path: Path) -> None:
    path = _write(tmp_path, "spring.xml", _mjcf().replace('name="c2" axis="0 1 0"',
                                                          'name="c2" axis="0 1 0" stiffness="30" springref="0.3"'))
    assert "joint springs not in the model (stiffness: c2 30)" in fs.load_robot(path, ee="tip").limit_notes
    assert "spring" not in fs.load_robot(_write(tmp_path, "plain.xml", _mjcf()), ee="tip").limit_notes


def test_a_directory_or_a_device_is_named_as_such(tmp_path: Path) -> None:
    """Before, each was 'no such file'."""
    with pytest.raises(fs.RobotModelError, match="and it is a directory$"):
        fs.load_robot(tmp_path)
    with pytest.raises(fs.RobotModelError, match="and not a regular file$"):
        fs.load_robot("/dev/null")
    with pytest.raises(fs.RobotModelError, match="and no such file$"):
        fs.load_robot(tmp_path / "nope.xml")
    with pytest.raises(fs.RobotModelError, match="^no robot '': give a shipped robot's name"):
        fs.load_robot("")  # Path('') is '.', a directory
