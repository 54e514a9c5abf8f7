"""Trajectory generation (section 3.1, (A.6)): Ruckig, one degree of freedom per task component.

Every cycle the generator is re-seeded from the current state of motion of
the task ("a new trajectory from the current state of motion to the target
state of motion", 3.1) and returns the state one sample ahead,
(x_gen_{k+1}, ẋ_gen_{k+1}). Components in P mode use Ruckig's position
interface, components in V mode its velocity interface. The P components are
time-synchronised (they reach their targets together, so a move from rest is
a straight line in task space and a multi-axis approach does not drop one
axis first into a part); the V components are not.
The seed is chosen by the controller (``docs/admittance.md``: compliant
components are seeded with the measured velocity minus the admittance's own).
"""

from __future__ import annotations

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Synchronization

from forceskills.control.kernels import ruckig_inputs


class TrajectoryGenerator:
    """Ruckig over ``m`` independent components, sampled at ``ts``."""

    def __init__(self, m: int, ts: float) -> None:
        self.m = m
        self.ts = ts
        self._otg = Ruckig(m, ts)
        self._inp = InputParameter(m)
        self._out = OutputParameter(m)
        self._inp.synchronization = Synchronization.Time
        self._interfaces = [ControlInterface.Position] * m
        self._inp.per_dof_control_interface = list(self._interfaces)
        self._inp.per_dof_synchronization = [Synchronization.Time] * m
        self._vmode = np.zeros(m, dtype=bool)
        self._pmode = np.ones(m, dtype=bool)
        self._differs = np.zeros(m, dtype=bool)
        self._zeros = np.zeros(m)
        self._inp.target_acceleration = self._zeros.tolist()
        self._tp = np.zeros(m)
        self._tv = np.zeros(m)
        self._ac = np.zeros(m)
        self._nlim = np.zeros(m)
        self.x_next = np.zeros(m)
        self.v_next = np.zeros(m)
        self.a_next = np.zeros(m)
        self.failed = False
        self._first = True

    def _update(self) -> Result:
        try:
            return self._otg.update(self._inp, self._out)
        except Exception:  # ruckig raises RuckigError on some invalid inputs
            return Result.Error

    def step(
        self,
        x: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        velocity_mode: np.ndarray,
        target: np.ndarray,
        v_max: np.ndarray,
        a_max: np.ndarray,
        j_max: np.ndarray,
        limits_changed: bool = True,
    ) -> bool:
        """Re-seed at (x, v, a) and sample the trajectory at Ts.

        ``target`` holds positions for P components and velocities for V
        components (``velocity_mode`` True). Returns False (and holds the
        seed, decelerating at a_max) when Ruckig rejects the input.
        ``limits_changed=False``: the limits are the last call's (not handed over again).
        """
        inp = self._inp
        if np.count_nonzero(np.not_equal(velocity_mode, self._vmode, out=self._differs)):
            self._vmode[:] = velocity_mode
            np.logical_not(self._vmode, out=self._pmode)
            self._interfaces = [ControlInterface.Velocity if vm else ControlInterface.Position
                                for vm in velocity_mode]
            inp.per_dof_control_interface = list(self._interfaces)
            # position targets arrive together (a straight line in task space when
            # they start at rest); velocity targets each on their own
            inp.per_dof_synchronization = [Synchronization.No if vm else Synchronization.Time
                                           for vm in velocity_mode]
        # (Ruckig's inputs are set from lists: from a list the binding copies
        # the doubles, from an array it converts element by element)
        inp.current_position = x.tolist()
        inp.current_velocity = v.tolist()
        # Ruckig wants current velocities/accelerations that respect the limits
        # only for position targets; it brakes on its own otherwise.
        ac, tp, tv = self._ac, self._tp, self._tv
        ruckig_inputs(a, target, velocity_mode, v_max, a_max, ac, tp, tv)
        inp.current_acceleration = ac.tolist()
        inp.target_position = tp.tolist()
        inp.target_velocity = tv.tolist()
        if limits_changed or self._first:
            inp.max_velocity = v_max.tolist()
            inp.max_acceleration = a_max.tolist()
            inp.max_jerk = j_max.tolist()
            self._first = False
        res = self._update()
        if res not in (Result.Working, Result.Finished) and self._pmode.any():
            # Ruckig's time synchronization can fail on residuals of 1e-12 with a sync time of
            # microseconds ("error in step 2 ... for t sync: 0.000002", pantor/ruckig#160): the
            # same input without synchronization, once, before the fallback below
            inp.per_dof_synchronization = [Synchronization.No] * self.m
            res = self._update()
            inp.per_dof_synchronization = [Synchronization.No if vm else Synchronization.Time
                                           for vm in self._vmode]
        if res in (Result.Working, Result.Finished):
            self.x_next[:] = self._out.new_position
            self.v_next[:] = self._out.new_velocity
            self.a_next[:] = self._out.new_acceleration
            self.failed = False
            return True
        # fallback: decelerate at a_max toward zero velocity
        ts = self.ts
        dv = np.clip(-v, -a_max * ts, a_max * ts)
        self.v_next[:] = v + dv
        self.x_next[:] = x + 0.5 * ts * (v + self.v_next)
        self.a_next[:] = dv / ts
        self.failed = True
        return False
