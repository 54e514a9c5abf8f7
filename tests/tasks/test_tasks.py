"""Task variables (3), (45), (46): analytic J and J̇q̇ against central finite differences."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from kinematics_helpers import fd_dJdq, fd_jacobian

import forceskills as fs
from forceskills.errors import TaskError
from forceskills.tasks import COMPONENTS, PoseTask
from forceskills.tasks.euler import euler_to_matrix, matrix_to_euler, rate_matrix, rate_matrix_inverse

YUMI = fs.load_robot("yumi")
PANDA = fs.load_robot("panda")

SUBSETS = [("x", "y", "z", "phi", "theta", "psi"), ("x", "y", "z", "phi", "theta"), ("z", "psi"), ("phi",),
           ("theta",), ("x", "psi")]

CASES = [
    ("yumi-abs", YUMI, "tcp_right", None, None),
    ("yumi-rel", YUMI, "tcp_right", "tcp_left", None),
    ("yumi-rel-lf", YUMI, "tcp_right", "tcp_left", "right"),
    ("panda-abs", PANDA, "tcp", None, None),
    ("panda-rel", PANDA, "tcp", "panda_link3", None),
]


def _state(robot: fs.RobotModel, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = robot.random_configuration(rng, margin=0.1)
    v = rng.normal(size=robot.nq)
    return q, v


@pytest.mark.parametrize(("label", "robot", "follower", "leader", "fj"), CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("comps", SUBSETS, ids=["-".join(s) for s in SUBSETS])
def test_jacobian_and_dJdq_match_finite_differences(label: str, robot: fs.RobotModel, follower: str,
                                                    leader: str | None, fj: str | None,
                                                    comps: tuple[str, ...]) -> None:
    task = PoseTask(robot, follower, leader, comps, follower_joints=fj)
    for seed in range(4):
        q, v = _state(robot, seed)
        st = task.evaluate(q, v)
        if st.singular:
            continue
        J, dJdq, xdot, drift = st.J.copy(), st.dJdq.copy(), st.xdot.copy(), st.drift.copy()
        Jfd = fd_jacobian(task, q)
        # the restricted Jacobian is the full one's follower columns; the rest is drift
        assert np.abs(J - Jfd[:, st.columns]).max() < 1e-7 * max(1.0, np.abs(Jfd).max())
        assert np.allclose(xdot, Jfd @ v, atol=1e-6)
        others = np.setdiff1d(np.arange(robot.nq), st.columns)
        assert np.allclose(drift, Jfd[:, others] @ v[others], atol=1e-6)
        a_fd = fd_dJdq(task, q, v)
        scale = max(1.0, np.abs(a_fd).max())
        assert np.abs(dJdq - a_fd).max() < 2e-5 * scale


def test_leader_follower_columns() -> None:
    task = PoseTask(YUMI, "tcp_right", "tcp_left", COMPONENTS, follower_joints="right")
    assert list(task.columns) == list(range(7, 14))
    full = PoseTask(YUMI, "tcp_right", "tcp_left", COMPONENTS)
    assert list(full.columns) == list(range(14))


def test_relative_value_matches_poses() -> None:
    q, _ = _state(YUMI, 7)
    task = PoseTask(YUMI, "tcp_right", "tcp_left", COMPONENTS)
    x = task.evaluate(q, np.zeros(14)).x
    TL, TF = YUMI.frame_pose(q, "tcp_left"), YUMI.frame_pose(q, "tcp_right")
    rel = np.linalg.inv(TL) @ TF
    assert np.allclose(x[:3], rel[:3, 3], atol=1e-12)
    assert np.allclose(euler_to_matrix(*x[3:]), rel[:3, :3], atol=1e-12)


def test_euler_roundtrip_and_rates() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        e = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        assert np.allclose(matrix_to_euler(euler_to_matrix(*e)), e, atol=1e-10)
        T = rate_matrix(e[0], e[1])
        assert np.allclose(T @ rate_matrix_inverse(e[0], e[1]), np.eye(3), atol=1e-9)
        # ω = T ė: skew(ω) = Ṙ Rᵀ by finite differences
        ed = rng.normal(size=3)
        h = 1e-6
        Rd = (euler_to_matrix(*(e + h * ed)) - euler_to_matrix(*(e - h * ed))) / (2 * h)
        W = Rd @ euler_to_matrix(*e).T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.allclose(w, T @ ed, atol=1e-7)


def test_euler_singularity_is_flagged() -> None:
    """Drive θ to 90° with Newton steps on the θ row (which needs no T⁻¹) and
    check the state is flagged there, and not at a regular pose."""
    task = PoseTask(PANDA, "tcp", None, ("phi", "theta", "psi"))
    theta_only = PoseTask(PANDA, "tcp", None, ("theta",))
    q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    assert not task.evaluate(q, np.zeros(7)).singular
    for _ in range(50):
        st = theta_only.evaluate(q, np.zeros(7))
        err = np.pi / 2 - st.x[0]
        q = q + np.linalg.pinv(st.J) @ np.array([err])
    assert abs(theta_only.evaluate(q, np.zeros(7)).x[0] - np.pi / 2) < 1e-9
    st = task.evaluate(q, np.zeros(7))
    assert st.singular and abs(st.cos_theta) < 1e-6
    # the θ component alone never needs the inverse rate matrix
    assert not theta_only.evaluate(q, np.zeros(7)).singular


@pytest.mark.parametrize("bad", [("w",), (), ("x", "x")])
def test_bad_components(bad: tuple[str, ...]) -> None:
    with pytest.raises(TaskError):
        PoseTask(PANDA, "tcp", None, bad)


def test_bad_frames_and_groups() -> None:
    with pytest.raises(fs.RobotModelError):
        PoseTask(PANDA, "nope", None, ("x",))
    with pytest.raises(TaskError, match="no joint group"):
        PoseTask(YUMI, "tcp_right", "tcp_left", ("x",), follower_joints="middle")
    with pytest.raises(TaskError, match="differ"):
        PoseTask(YUMI, "tcp_right", "tcp_right", ("x",))


def test_component_aliases_and_order() -> None:
    t = PoseTask(PANDA, "tcp", None, "ψ z")
    assert t.components == ("z", "psi")
    assert list(itertools.chain(t.components)) == ["z", "psi"]


@pytest.mark.parametrize("joints, why", [([], "at least one"), (["yumi_joint_1_r", "yumi_joint_1_r"], "twice")])
def test_follower_joints_name_each_joint_once(joints: list[str], why: str) -> None:
    """No joint at all gave a task whose Jacobian is zero: its axes could never move, every cycle ok."""
    with pytest.raises(TaskError, match=why):
        PoseTask(YUMI, "tcp_right", "tcp_left", ("x",), follower_joints=joints)


@pytest.mark.parametrize("name", ["rel.z", "my task", " ", "a\tb"])
def test_a_task_name_has_no_dot_or_space(name: str) -> None:
    """The axes are named TASK.COMPONENT: a dot or a space in the task's name makes names a program
    cannot write, or reads as another axis."""
    with pytest.raises(TaskError, match="task name"):
        PoseTask(PANDA, "tcp", None, ("x",), name=name)
