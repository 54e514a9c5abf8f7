"""The generalized-momentum observer (42)-(43) and the wrench map (44) on a
pure MuJoCo simulation of the YuMi (the plant of ``sim/pipette_scene.py``
without parts): known external forces at the TCP, no force, and the rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceskills.errors import ConfigError
from forceskills.estimation import FrictionModel, MomentumObserver, WrenchBlock, WrenchEstimator
from forceskills.scenarios.cells import SimulatedCell, make_pipette_cell
from forceskills.sim import pipette_scene as ps

K_R = 60.0


def _bare_cell(friction: bool = True, torque_noise: float = 0.0, gain: float = K_R) -> SimulatedCell:
    """The YuMi plant without parts, the observer on its measured torques (the robot at rest at start)."""
    return make_pipette_cell("bare", {"friction_scale": 1.0 if friction else 0.0, "torque_noise_Nm": torque_noise,
                                      "observer_gain": gain})


def _apply_tcp_force(cell: SimulatedCell, F: np.ndarray) -> None:
    """xfrc_applied acts at the body's CoM: add the moment of F about it for the TCP offset."""
    m, d = cell.plant.model, cell.plant.data
    b = m.body("yumi_link_7_r").id
    s = m.site("tcp_right").id
    d.xfrc_applied[b, :3] = F
    d.xfrc_applied[b, 3:] = np.cross(d.site_xpos[s] - d.xipos[b], F)


@pytest.mark.mujoco
def test_static_tcp_force_is_recovered() -> None:
    cell = _bare_cell(friction=True)
    q, v, _ = cell.cell.read()
    q0 = q.copy()
    F = np.array([1.0, -0.5, 2.0])
    for _ in range(100):  # 0.4 s, i.e. 24 time constants
        _apply_tcp_force(cell, F)
        cell.cell.write(q0, np.zeros(14))
        q, v, mu = cell.cell.read()
    qt, _ = cell.plant.true_joint_state()
    J = cell.controller.robot.frame_jacobian(qt, "tcp_right")
    tau_expected = J[:3].T @ F
    # τ_ext = Jᵀ F: measured error 1e-4 N·m (friction model known, robot at rest)
    assert np.abs(cell.observer.r - tau_expected).max() < 2e-3
    # µ on rel.x,y,z is F in the leader frame; no moment about the TCP
    RL = cell.world._leader_frame_pose().rotation
    assert np.abs(mu[:3] - RL.T @ F).max() < 5e-3  # measured 4e-4 N
    assert np.abs(mu[3:6]).max() < 2e-3
    # the truth path (evaluation only) sees the same wrench
    assert np.abs(cell.true_wrench()[:3] - RL.T @ F).max() < 1e-6


@pytest.mark.mujoco
def test_first_order_convergence_at_rate_KR() -> None:
    cell = _bare_cell(friction=False)
    q, v, _ = cell.cell.read()
    q0 = q.copy()
    F = np.array([0.0, 0.0, -1.5])
    frac = []
    for _k in range(60):
        _apply_tcp_force(cell, F)
        cell.cell.write(q0, np.zeros(14))
        cell.cell.read()
        tau = cell.true_external_torque()
        big = np.abs(tau) > 0.05
        frac.append(float(np.mean(cell.observer.r[big] / tau[big])))
    t = cell.ts * (np.arange(60) + 1)
    expected = 1.0 - np.exp(-K_R * t)  # exact discretisation of (43)
    assert np.abs(np.array(frac) - expected).max() < 0.01
    # fitted first-order rate
    sel = (t > 0.004) & (t < 0.06)
    rate = -np.polyfit(t[sel], np.log(1.0 - np.array(frac)[sel]), 1)[0]
    assert rate == pytest.approx(K_R, rel=0.03)


def _joint_motion(cell: SimulatedCell, seconds: float, amp: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Follower-arm sinusoid (0.5 Hz), commanded like the controller does:
    (34) from the measured state with a joint-space PD acceleration."""
    q, v, _ = cell.cell.read()
    q0 = q.copy()
    ts = cell.ts
    w = 2 * math.pi * 0.5
    A = np.zeros(14)
    A[7:] = amp
    mus, trues = [], []
    for k in range(int(seconds / ts)):
        t = k * ts
        qd, vd, ad = q0 + A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)
        a = ad + 400.0 * (qd - q) + 40.0 * (vd - v)
        cell.cell.write(q + ts * v + 0.5 * ts * ts * a, v + ts * a)
        q, v, mu = cell.cell.read()
        if k > 25:
            mus.append(mu.copy())
            trues.append(cell.true_wrench().copy())
    return np.array(mus), np.array(trues)


@pytest.mark.mujoco
def test_no_force_during_motion_estimate_stays_near_zero() -> None:
    cell = _bare_cell(friction=True)
    mus, trues = _joint_motion(cell, 2.0)
    assert np.abs(trues).max() < 1e-9  # nothing touches the robot
    f = mus[:, :3]
    # measured: rms ≤ 0.025 N, max 0.19 N (Coulomb friction at the velocity reversals)
    assert np.sqrt((f ** 2).mean(axis=0)).max() < 0.04
    assert np.abs(f).max() < 0.25
    assert np.abs(mus[:, 3:6]).max() < 0.06


@pytest.mark.mujoco
def test_no_force_during_motion_without_friction_is_tight() -> None:
    cell = _bare_cell(friction=False)
    mus, _ = _joint_motion(cell, 1.0)
    # discretisation only (trapezoid on Cᵀq̇ − g over 4 ms): measured max 0.013 N
    assert np.abs(mus[:, :3]).max() < 0.03


@pytest.mark.mujoco
def test_torque_noise_is_filtered() -> None:
    cell = _bare_cell(friction=False, torque_noise=0.01)
    q, v, _ = cell.cell.read()
    q0 = q.copy()
    mus = []
    for k in range(250):
        cell.cell.write(q0, np.zeros(14))
        _, _, mu = cell.cell.read()
        if k > 25:
            mus.append(mu[:3].copy())
    # white 0.01 N·m per joint through the K_R low pass and (Jᵀ)†: a few 10 mN rms
    assert np.sqrt((np.array(mus) ** 2).mean()) < 0.05


def test_euler_discretisation_matches_exact_for_small_gain_step() -> None:
    robot = ps.pipette_robot_model()
    q = robot.neutral()
    v = np.zeros(14)
    exact = MomentumObserver(robot, gain=30.0)
    euler = MomentumObserver(robot, gain=30.0, method="euler")
    g = robot.gravity(q)
    tau_ext = np.linspace(-0.1, 0.1, 14)
    for obs in (exact, euler):
        obs.reset(q, v)
    for _k in range(200):
        # a robot at rest: the motor torque carries gravity minus the external torque
        exact.update(q, v, g - tau_ext, 0.004)
        euler.update(q, v, g - tau_ext, 0.004)
    np.testing.assert_allclose(exact.r, tau_ext, atol=1e-9)
    np.testing.assert_allclose(euler.r, tau_ext, atol=1e-9)
    with pytest.raises(ConfigError):
        MomentumObserver(robot, gain=-1.0)


def test_friction_model_is_part_of_gamma() -> None:
    robot = ps.pipette_robot_model()
    fm = FrictionModel(np.full(14, 0.5), np.full(14, 0.02), v_eps=0.01)
    obs = MomentumObserver(robot, gain=50.0, friction=fm)
    q = robot.neutral()
    v = np.full(14, 0.2)  # constant velocity: only gravity, Coriolis and friction
    out = np.zeros(14)
    tau_f = fm.torque(v, out).copy()
    C = robot.coriolis(q, v)
    # the motor torque that keeps p constant in the model (ṗ = τ + Cᵀq̇ − g − τ_f = 0)
    tau = robot.gravity(q) + tau_f - C.T @ v
    plain = MomentumObserver(robot, gain=50.0)
    for o in (obs, plain):
        o.reset(q, v)
        for _ in range(100):
            o.update(q, v, tau, 0.004)
    assert np.abs(obs.r).max() < 1e-9
    # without the friction model the friction shows up as an external torque
    np.testing.assert_allclose(plain.r, -tau_f, atol=1e-9)


def test_wrench_estimator_pseudo_inverse_and_blocks() -> None:
    rng = np.random.default_rng(0)
    J = np.zeros((12, 14))
    J[:6] = rng.normal(size=(6, 14))
    J[6:, :7] = rng.normal(size=(6, 7))
    mu = rng.normal(size=12)
    r = J.T @ mu
    est = WrenchEstimator(12, 14, [WrenchBlock(tuple(range(6)), tuple(range(7, 14))),
                                   WrenchBlock(tuple(range(6, 12)), tuple(range(7)))])
    np.testing.assert_allclose(est.estimate(J, r), mu, atol=1e-10)
    damped = WrenchEstimator.single(6, 7, damping=1e-3)
    A = rng.normal(size=(6, 7))
    np.testing.assert_allclose(damped.estimate(A, A.T @ mu[:6]), mu[:6], atol=1e-4)
    partial = WrenchEstimator(12, 14, [WrenchBlock(tuple(range(6)), tuple(range(7, 14)))])
    assert np.isnan(partial.estimate(J, r)[6:]).all()


def test_an_exactly_singular_block_gives_nan_not_an_exception() -> None:
    """A Panda at q = 0 has an exactly singular 6 x 7 J (A Aᵀ's pivot is 0): LAPACK's solve fails.
    The estimate of that block is NaN (the cell's wrench is then unknown, and the safety layer acts
    on it: docs/safety.md), nothing is raised or printed in the loop, and the blocks before it keep
    their values. The next J that is regular again gives the estimate again."""
    import warnings

    rng = np.random.default_rng(1)
    J = np.zeros((12, 14))
    J[:6, 7:] = rng.normal(size=(6, 7))
    J[6:11, :5] = np.eye(5)  # the second block's sixth row is 0: rank 5
    mu = rng.normal(size=12)
    r = J.T @ mu
    est = WrenchEstimator(12, 14, [WrenchBlock(tuple(range(6)), tuple(range(7, 14))),
                                   WrenchBlock(tuple(range(6, 12)), tuple(range(7)))])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = est.estimate(J, r).copy()
    np.testing.assert_allclose(got[:6], mu[:6], atol=1e-10)
    assert np.isnan(got[6:]).all()
    J[11, :7] = rng.normal(size=7)
    np.testing.assert_allclose(est.estimate(J, J.T @ mu), mu, atol=1e-10)


@pytest.mark.mujoco
def test_cell_task_jacobian_is_the_controllers() -> None:
    """The wrench source's J (its own workspace, the same task definitions) is the controller's."""
    cell = _bare_cell()
    q = cell.controller.robot.random_configuration(np.random.default_rng(3), 0.3)
    cell.controller.evaluate_tasks(q, np.zeros(14))
    src = cell.cell.wrench
    np.testing.assert_allclose(src.stack.jacobian(q, src.workspace), cell.controller.J, atol=1e-12)
    assert src.workspace.data is not cell.controller.workspace.data


def _free_motion_samples(robot, ticks: int, brake_at: int, dt: float = 0.001):
    """A free motion (τ_ext = 0) sampled at 1 kHz: q, q̇ and the motor torque τ = M q̈ + C q̇ + g at
    every tick. Every joint moves at 0.5 rad/s and brakes hard for 8 ticks from ``brake_at`` (as a
    robot holding its last command does when the link stalls) to 0.1 rad/s."""
    import pinocchio as pin

    data = robot.model.createData()
    q = robot.neutral().copy()
    v = np.full(14, 0.5)
    out = []
    for k in range(ticks):
        a = np.full(14, -50.0) if brake_at <= k < brake_at + 8 else np.zeros(14)
        out.append((q.copy(), v.copy(), pin.rnea(robot.model, data, q, v, a).copy()))
        q = q + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
    return out


def test_a_gap_in_the_samples_holds_the_estimate() -> None:
    """After missed ticks the period's mean torque is only the samples seen: (42) puts the missing
    impulse into r (a false force), :meth:`MomentumObserver.hold` keeps r across the gap and the
    next step resumes from the new momentum. The robot moves fast and free (τ_ext = 0)."""
    robot = ps.pipette_robot_model()
    samples = _free_motion_samples(robot, 400, brake_at=204)
    n_tick = 4

    def run(gap_mode: str | None) -> np.ndarray:
        obs = MomentumObserver(robot, gain=50.0)
        rmax = np.zeros(14)
        k = 0
        obs.reset(samples[0][0], samples[0][1])
        while k + n_tick < len(samples):
            gap = gap_mode is not None and k == 200
            step = 20 if gap else n_tick  # a 16 ms stall: 16 ticks never read
            acting = samples[k:k + step]  # the torques over the interval (each acts for its tick)
            seen = acting[-4:] if gap else acting
            tau = np.mean([s[2] for s in seen], axis=0)
            q, v = samples[k + step][0], samples[k + step][1]
            if gap and gap_mode == "hold":
                obs.hold(q, v, step * 0.001)
            else:
                obs.update(q, v, tau, step * 0.001)
            rmax = np.maximum(rmax, np.abs(obs.r))
            k += step
        return rmax

    clean, naive, held = run(None), run("update"), run("hold")
    # the discretisation's own error on this motion, without a gap
    assert clean.max() < 0.3, clean.max()
    # the gap read as a torque: several N·m; held, no worse than without a gap
    assert naive.max() > 10 * clean.max(), (naive.max(), clean.max())
    assert held.max() <= 1.05 * clean.max(), (held.max(), clean.max())
    # a held observer still converges: the static test's force after a hold
    obs = MomentumObserver(robot, gain=50.0)
    q = robot.neutral()
    g = robot.gravity(q)
    obs.reset(q, np.zeros(14))
    obs.hold(q, np.zeros(14), 0.02)
    tau_ext = np.linspace(-0.2, 0.2, 14)
    for _ in range(300):
        obs.update(q, np.zeros(14), g - tau_ext, 0.004)
    np.testing.assert_allclose(obs.r, tau_ext, atol=1e-6)


@pytest.mark.parametrize("block, why", [
    (WrenchBlock((0, 0, 1), (0, 1, 2, 3)), "twice"),
    (WrenchBlock((0, 1), (2, 2, 3)), "twice"),
    (WrenchBlock((0, 1.5), (0, 1, 2)), "integers"),  # type: ignore[arg-type]
    (WrenchBlock((0, 1), (0, True)), "integers"),  # type: ignore[arg-type]
])
def test_a_block_names_each_row_and_column_once_by_its_index(block: WrenchBlock, why: str) -> None:
    """A repeated row gave a singular A Aᵀ, so NaN for the whole block with no error; a repeated
    column counted a joint twice; a float index was truncated (1.5 read as row 1)."""
    with pytest.raises(ConfigError, match=why):
        WrenchEstimator(6, 7, [block])
