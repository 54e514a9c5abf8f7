"""The peg-in-hole cell for any arm from its file (``sim/arm_peg.py``, ``scenarios/cells.py: make_arm_cell``).

Every run is a real MuJoCo simulation of ``examples/plunger_insertion.task``,
unchanged, on an arm from example-robot-data's files: the start pose found from
the arm's kinematics, the servo's gains from its mass matrix, the file's joint
friction in the plant, the wrench estimated by the momentum observer; the true
wrench is used for the assertions only.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from forceskills.errors import ConfigError
from forceskills.robots.loader import example_robot_data as erd
from forceskills.robots.loader import load_robot
from forceskills.scenarios import run_scenario
from forceskills.scenarios.cells import make_arm_cell
from forceskills.sim.arm_description import arm_spec
from forceskills.sim.peg_hole import PegGeometry

GEOMETRY = PegGeometry()
#: the program's stop-release threshold: the free-motion estimate must stay below it
F_DOWN = 0.5
#: (file, ee, extra keys): 6-joint UR5 and Kinova (3 continuous joints), 7-joint xArm7 (joint friction
#: 1 N·m and damping 2-10 N·m·s/rad in its file), Panda and Baxter's right arm (the other arm, head and
#: grippers rigid). These insert at seeds 0-4 (docs/robots.md); the Z1 (friction 1-2 N·m) at 2 of 5.
ARMS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", {}),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", {}),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef", {}),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp", {}),
    "baxter": ("baxter_description/urdf/baxter.urdf", "right_gripper", {}),
}

pytestmark = pytest.mark.mujoco


def _run(path: Path | str, ee: str, **kw: Any) -> dict[str, Any]:
    return run_scenario("peg-in-hole", {"robot": str(path), "ee": ee, **kw})


#: the xArm7 stops on the chamfer (|Fz| >= 1 N) and, its Stop no longer winding the command on into
#: the chamfer (issue 14), stands still there; the paper's program took the force above f_down for
#: 0.2 s for the bottom (released 8.3-8.7 mm deep at seeds 0-4). The shipped program tells the
#: bottom from the chamfer by the depth (issue 17) and inserts.


@pytest.mark.parametrize("arm", list(ARMS))
def test_arm_from_its_file_inserts_the_peg(arm: str) -> None:
    """Inserted to the bore's bottom, no false stop, and the free-motion estimate error below the
    program's 0.5 N release threshold (measured 0.015-0.06 N RMS, docs/robots.md)."""
    f, ee, extra = ARMS[arm]
    rep = _run(erd(f), ee, **extra)
    m = rep["metrics"]
    assert rep["success"] and m["inserted"], rep["trace"]
    assert [e["state"] for e in rep["trace"]][-1] == "done"
    assert abs(m["insertion_depth_mm"] - GEOMETRY.bore_depth) <= 0.5
    assert m["false_stops"] == 0
    assert m["free_motion_estimate_rmse_N"] < F_DOWN and m["free_motion_s"] >= 0.2
    assert rep["controller"]["qp_failures"] == 0
    cell = rep["arm_cell"]
    g = cell["servo_gains"]
    assert g["dt_lambda_MinvKd"] <= 1.0 + 1e-9 and g["dt_omega_MinvKp"] <= 0.3 + 1e-9
    assert max(g["tip_stiffness_N_m"]) <= 1500.0 + 1e-6


def test_friction_is_read_as_contact_without_its_bound() -> None:
    """The xArm7's file friction (1 N·m per joint, a MuJoCo frictionloss: a constraint force the
    solver picks anywhere in ±F_c, not a function of q̇): without the bound the estimate reads it
    as contact in free motion (measured 1.71 N RMS with the damping only, 2.03 N with the file's
    Coulomb friction as tanh(q̇/0.01), and false stops); with it 0.056 N."""
    f, ee, _ = ARMS["xarm7"]
    errs = {}
    for kind in ("viscous", "coulomb", "bounded"):
        rep = _run(erd(f), ee, observer_friction=kind)
        errs[kind] = rep["metrics"]["free_motion_estimate_rmse_N"]
    assert errs["viscous"] > 1.0 and errs["coulomb"] > 1.0, errs
    assert errs["bounded"] < 0.1, errs


def test_friction_added_to_a_file_without_it(tmp_path: Path) -> None:
    """The UR5's file with 1.5 N·m of friction and 2 N·m·s/rad of damping on every joint (its file
    has none): it inserts without a false stop, the estimate in free motion below 0.5 N."""
    src = erd("ur_description/urdf/ur5_robot.urdf")
    root = src.parents[3]  # .../example-robot-data/robots/ur_description/urdf -> .../example-robot-data
    text = src.read_text().replace('damping="0.0" friction="0.0"', 'damping="2.0" friction="1.5"')
    text = text.replace("package://example-robot-data/", f"{root}/")
    path = tmp_path / "ur5_friction.urdf"
    path.write_text(text)
    assert load_robot(path, ee="tool0").model.friction.tolist() == [1.5] * 6
    rep = _run(path, "tool0")
    m = rep["metrics"]
    assert rep["success"] and m["inserted"] and m["false_stops"] == 0, rep["trace"]
    assert m["free_motion_estimate_rmse_N"] < F_DOWN
    assert rep["arm_cell"]["joint_frictionloss"] == [1.5] * 6


def test_start_pose_hole_and_peg_from_the_arms_kinematics() -> None:
    """The tool axis straight down at the start, the hole's rim the program's 30 mm below the tip,
    the peg held where the controller's model puts the tip, the plant's mass matrix the model's."""
    f, ee, _ = ARMS["ur5"]
    sim = make_arm_cell({"robot": str(erd(f)), "ee": ee})
    robot = sim.controller.robot
    q, _ = sim.plant.true_joint_state()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    tip, hole = data.oMf[robot.frame_id("peg_tip")], data.oMf[robot.frame_id("hole")]
    np.testing.assert_allclose(tip.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(hole.translation - tip.translation, [0.0, 0.0, -GEOMETRY.gap * 1e-3], atol=1e-6)
    m, d = sim.plant.model, sim.plant.data
    peg = m.body("plunger").id
    np.testing.assert_allclose(d.xpos[peg], tip.translation, atol=1e-9)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    da = sim.plant.dadr
    np.testing.assert_allclose(M[np.ix_(da, da)], robot.mass_matrix(q), atol=1e-12)
    pose = sim.info["start_pose"]
    assert pose["feasible"] >= 1 and pose["sigma_min_m"] > 0.05 and not pose["given"]
    # in front of the arm: +x of its base point, within the search's ±30°
    rel = np.array(pose["tip_m"]) - np.array(pose["base_point_m"])
    assert rel[0] > 0 and abs(math.degrees(math.atan2(rel[1], rel[0]))) <= 30.0 + 1e-6
    sim.close()


def test_locked_joint_outside_zero_sits_where_the_model_locks_it(tmp_path: Path) -> None:
    """A finger whose range excludes 0 is locked at its lower limit by the loader; the plant's rigid
    finger sits there too (the body moved by the joint's motion, not left at the file's zero)."""
    urdf = """<robot name="arm">
  <link name="base"/><link name="l1"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="finger"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0"
    iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="grip" type="revolute"><parent link="l1"/><child link="finger"/><origin xyz="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit lower="0.4" upper="1.0" effort="1" velocity="1"/></joint>
</robot>"""
    path = tmp_path / "arm.urdf"
    path.write_text(urdf)
    robot = load_robot(path, joints=["j1"])
    spec = arm_spec(path, ["j1"]).spec
    spec.compiler.fusestatic = False
    m = spec.compile()
    d = mujoco.MjData(m)
    for q1 in (0.0, 0.7, -2.0):
        d.qpos[0] = q1
        mujoco.mj_kinematics(m, d)
        robot.update_kinematics(np.array([q1]))
        T = robot.data.oMf[robot.frame_id("finger")]
        b = m.body("finger").id
        np.testing.assert_allclose(d.xpos[b], T.translation, atol=1e-12)
        np.testing.assert_allclose(d.xmat[b].reshape(3, 3), T.rotation, atol=1e-12)


def test_refusals_are_one_line() -> None:
    f, _, _ = ARMS["ur5"]
    with pytest.raises(ConfigError, match="ee=FRAME"):
        make_arm_cell({"robot": str(erd(f))})
    with pytest.raises(ConfigError, match="6- or 7-joint"):
        make_arm_cell({"robot": str(erd("so_arm_description/urdf/so101.urdf")), "ee": "gripper_frame_link"})
    with pytest.raises(ConfigError, match="shipped Panda"):
        make_arm_cell({"robot": "panda", "ee": "tcp"})
    with pytest.raises(ConfigError, match="tool_axis"):
        make_arm_cell({"robot": str(erd(f)), "ee": "tool0", "tool_axis": "w"})
    with pytest.raises(ConfigError, match="q_start needs 6"):
        make_arm_cell({"robot": str(erd(f)), "ee": "tool0", "q_start": "0,0,0"})
    with pytest.raises(ConfigError, match="only with robot=PATH"):
        run_scenario("peg-in-hole", {"ee": "tool0"})


@pytest.mark.parametrize("arm", ["panda-cell", "ur5", "xarm7"])
def test_the_true_wrench_is_a_known_force_on_the_peg(arm: str) -> None:
    """A known force on the held peg at its tip (MuJoCo's xfrc_applied, the arm holding still): the truth's
    change is that force in the hole frame, with no moment at the tip, and the sensorless estimate agrees.
    The Panda cell's truth (WeldTorqueTruth) and the xArm7's (ConstraintTorqueTruth: its file has joint
    friction). Before this test only z was checked: a truth mirrored, turned 90° about the hole's axis or
    without its lateral part passed every arm-file test (found by an audit at issue 15's stop 30)."""
    if arm == "panda-cell":
        sim = make_arm_cell({"robot": "panda"})
    else:
        f, ee, extra = ARMS[arm]
        sim = make_arm_cell({"robot": str(erd(f)), "ee": ee, **extra})
    m, d = sim.plant.model, sim.plant.data
    peg = m.body("plunger").id
    q, _, _ = sim.cell.read()
    q0 = q.copy()
    zero = np.zeros(len(q0))

    def hold(cycles: int, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(cycles):
            d.xfrc_applied[peg, :3] = force
            d.xfrc_applied[peg, 3:] = np.cross(d.xpos[peg] - d.xipos[peg], force)  # the force at the tip
            sim.cell.write(q0, zero)
            sim.cell.read()
        return sim.true_wrench().copy(), sim.cell.mu.copy()

    t0, e0 = hold(100, np.zeros(3))
    F = np.array([1.0, -0.5, 2.0])  # world
    t1, e1 = hold(150, F)
    R = sim.controller.robot.frame_pose(q0, "hole")[:3, :3]  # the hole frame (the arm's base is the world's)
    expected = R.T @ F
    assert np.abs((t1 - t0)[:3] - expected).max() < 1e-3, (t1 - t0, expected)
    assert np.abs((t1 - t0)[3:]).max() < 1e-3
    if arm != "xarm7":  # the xArm7's estimate reads these 1-2 N·m as its joints' friction (its dead zone)
        assert np.abs((e1 - e0)[:3] - expected).max() < 0.1, (e1 - e0, expected)  # the observer settled (0.6 s)
