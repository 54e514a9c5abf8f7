"""The trajectory generator on inputs Ruckig's time synchronization fails on (pantor/ruckig#160)."""

from __future__ import annotations

import numpy as np

from forceskills.control.trajectory import TrajectoryGenerator

# a peg-in-hole cycle of 'Compliant x y [M = 1 kg, D = 10 Ns/m]': x, y in velocity mode, the other ten
# components hold their positions, 1e-12 away, at 1e-10 m/s: Ruckig raised "error in step 2 in dof: 4
# for t sync: 0.000002", and 20 of the state's 75 cycles were flagged trajectory_generation
X = np.array([3.091468424548462e-07, -1.408893110031919e-08, -0.1100000000008994, -7.975918132331686e-14,
              -7.742643754194945e-13, 7.840345178720201e-13, 0.3600000000065035, 0.05000000000266679,
              0.01999999998657988, 1.570796326792447, -1.373701951350757e-12, 1.570796326794706])
V = np.array([1.18391492830573e-11, 2.831472724470693e-11, 1.253104909578311e-11, -3.403520886552388e-11,
              1.395295201001051e-10, -3.825905235425307e-11, 1.971214259833605e-18, 8.38252830805365e-19,
              7.50979376338209e-15, -6.975492626079686e-16, -5.819878582228991e-16, -2.032569868805618e-15])
TARGET = np.array([0.0, 0.0, -0.1100000000010162, -2.040347713442326e-13, -1.690783351825122e-13,
                   5.870120786973044e-13, 0.3600000000065036, 0.05000000000266684, 0.01999999998657983,
                   1.570796326792447, -1.373590929048294e-12, 1.570796326794706])
VMODE = np.array([True, True] + [False] * 10)
V_MAX = np.array([0.25] * 3 + [1.0] * 3 + [0.25] * 3 + [1.0] * 3)


def test_a_synchronization_ruckig_fails_on_is_retried_without_it() -> None:
    gen = TrajectoryGenerator(12, 0.004)
    a = np.zeros(12)
    assert gen.step(X, V, a, VMODE, TARGET, V_MAX, 4 * V_MAX, 80 * V_MAX)
    assert not gen.failed
    # one step of 4 ms from 1e-12 away and 1e-10 m/s: the holding components stay where they are
    assert np.allclose(gen.x_next[2:], TARGET[2:], atol=1e-9) and np.abs(gen.v_next).max() < 1e-6
    # the retry leaves the synchronization as it was: a move of the P components from rest is synchronized
    start = TARGET.copy()
    start[2] += 0.01
    start[6] += 0.005
    gen.step(start, np.zeros(12), a, VMODE, TARGET, V_MAX, 4 * V_MAX, 80 * V_MAX)
    dz, dx = TARGET[2] - gen.x_next[2], TARGET[6] - gen.x_next[6]
    assert abs(dz / dx - 2.0) < 1e-6  # the straight line: both reach their targets together
