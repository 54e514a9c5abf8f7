"""The loader on description files written by others (example-robot-data's URDFs).

Each arm is chosen by its end-effector frame; the loaded model's frames must
be where MuJoCo's own URDF import puts them (1e-9 m), and the limits must be
the file's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from robots_helpers import fk_errors, urdf_limits

import forceskills as fs
from forceskills.robots.limits import DEFAULT_A_MAX
from forceskills.robots.loader import example_robot_data
from forceskills.robots.loader import example_robot_data as erd

# file, ee frame, expected controlled joints (the chain), joints the ee choice leaves out
ARMS = [
    ("ur_description/urdf/ur5_robot.urdf", "tool0", 6, ()),
    ("ur_description/urdf/ur10_robot.urdf", "tool0", 6, ()),
    ("xarm_description/urdf/xarm7.urdf", "link_eef", 7, ()),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", 6, ()),
    ("z1_description/urdf/z1.urdf", "gripperStator", 6, ("jointGripper",)),
    ("panda_description/urdf/panda.urdf", "panda_hand_tcp", 7, ("panda_finger_joint1", "panda_finger_joint2")),
    ("so_arm_description/urdf/so101.urdf", "gripper_frame_link", 5, ("gripper",)),
    ("baxter_description/urdf/baxter.urdf", "right_gripper", 7, ("left_s0", "head_pan", "r_gripper_l_finger_joint")),
    ("talos_data/robots/talos_left_arm.urdf", "wrist_left_ft_tool_link", 6, ("gripper_left_joint",)),
]


@pytest.mark.parametrize(("rel", "ee", "n", "left_out"), ARMS, ids=[a[0].split("/")[-1] for a in ARMS])
def test_arm_by_ee_matches_mujoco(rel: str, ee: str, n: int, left_out: tuple[str, ...]) -> None:
    path = erd(rel)
    r = fs.load_robot(path, ee=ee)
    assert r.nq == n
    assert not set(left_out) & set(r.joint_names)
    assert r.groups["arm"].tcp == ee and r.groups["arm"].joint_names == r.joint_names
    dp, dr, compared = fk_errors(r, path)
    assert compared >= n and dp < 1e-9 and dr < 1e-9, (dp, dr)
    ee_dp, ee_dr, _ = fk_errors(r, path, frames=[ee], seed=1)
    assert ee_dp < 1e-9 and ee_dr < 1e-9
    # speeds and efforts are the file's
    v, e = urdf_limits(path)
    for i, j in enumerate(r.joint_names):
        assert r.v_max[i] == v[j] and r.tau_max[i] == e[j]
    assert np.all(r.a_max == DEFAULT_A_MAX)
    assert r.limit_sources["v_max"] == ("file",) * n and r.limit_sources["a_max"] == ("default",) * n


def test_kinova_continuous_joints_are_unbounded_revolute() -> None:
    path = erd("kinova_description/robots/kinova.urdf")
    r = fs.load_robot(path, ee="j2s6s200_end_effector")
    cont = {"j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"}
    for i, j in enumerate(r.joint_names):
        assert r.unbounded[i] == (j in cont)
        kind = r.model.joints[r.model.getJointId(j)]
        assert kind.nq == 1 and kind.nv == 1
    # locking a continuous joint leaves a proper rotation (it was all zeros)
    wrist = fs.load_robot(path, joints=[j for j in r.joint_names if j != "j2s6s200_joint_6"])
    R = wrist.frame_pose(wrist.neutral(), "j2s6s200_end_effector")[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    dp, dr, _ = fk_errors(wrist, path, frames=["j2s6s200_end_effector"])
    assert dp < 1e-9 and dr < 1e-9


def test_shipped_panda_and_its_file_agree() -> None:
    """The shipped Panda is example-robot-data's file, with Franka's accelerations."""
    shipped = fs.load_robot("panda")
    by_ee = fs.load_robot("panda", ee="tcp")
    assert by_ee.joint_names == shipped.joint_names
    assert np.array_equal(by_ee.v_max, shipped.v_max) and np.array_equal(by_ee.a_max, shipped.a_max)
    assert np.array_equal(shipped.tau_max, [87.0] * 4 + [12.0] * 3)
    dp, dr, _ = fk_errors(shipped, shipped.urdf_path)
    assert dp < 1e-9 and dr < 1e-9


def _all_erd_urdfs() -> list[Path]:
    return sorted(example_robot_data().rglob("*.urdf"))


def test_every_example_robot_data_urdf_loads_or_is_refused_in_one_line() -> None:
    """All of example-robot-data: every file either loads (and then passed the
    MuJoCo check at load) or is refused with one line naming the file."""
    loaded, refused = 0, []
    for path in _all_erd_urdfs():
        try:
            fs.load_robot(path)
            loaded += 1
        except fs.RobotModelError as exc:
            msg = str(exc)
            assert "\n" not in msg and f"'{path}'" in msg
            refused.append((path.name, msg))
    # refused: two structures without joints and a file without the robot name URDF requires
    assert sorted(n for n, _ in refused) == ["iris_simple.urdf", "quadrotor_base.urdf", "ur3.urdf"], refused
    assert loaded >= 60
