"""Which joint state the controller integrates (34) from: the measurement, or its own last command.

An external controller of a *position-controlled* robot (the YuMi's IRC5,
Franka's joint impedance) commonly integrates from its own last command: the
robot's servo tracks it, and the servo's tracking error is what presses on a
contact. Re-seeding from the measurement every cycle loses that error and
the robot can hardly build up a contact force. The command is
re-synchronised to the measurement when the two differ by more than
``resync_rad`` on any joint (a blocked arm), and on the first cycle.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from forceskills.compiled import prepare
from forceskills.runtime.safety_kernels import deviates


class FeedbackMode(str, Enum):
    """``measured``: integrate from the measured state; ``command``: from the last command."""

    MEASURED = "measured"
    COMMAND = "command"


class CommandFeedback:
    """The state the controller integrates from, given the measurement (buffers sized on first use)."""

    def __init__(self, mode: FeedbackMode | str = FeedbackMode.MEASURED, resync_rad: float = 0.02) -> None:
        from forceskills.errors import ConfigError

        try:
            self.mode = FeedbackMode(mode)
        except ValueError:
            raise ConfigError(f"feedback must be 'command' or 'measured', got '{mode}'") from None
        if not resync_rad > 0:
            raise ConfigError(f"resync_rad must be positive, got {resync_rad}")
        self.resync_rad = float(resync_rad)
        #: how often the command was re-synchronised to the measurement
        self.resyncs = 0
        self._q: np.ndarray | None = None
        self._v: np.ndarray | None = None
        self._v_meas: np.ndarray | None = None
        if self.mode is FeedbackMode.COMMAND:  # compiled before any loop
            prepare(deviates, np.zeros(1), np.zeros(1), self.resync_rad)

    @property
    def integrates_command(self) -> bool:
        return self.mode is FeedbackMode.COMMAND

    def state(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (q, q̇) for this cycle's controller step (the policy's own arrays or the measurement's)."""
        self._v_meas = v
        if self._q is None:
            return q, v
        assert self._v is not None
        if deviates(self._q, q, self.resync_rad):  # max |q_cmd − q| > resync_rad
            self._q[:] = q
            self._v[:] = v
            self.resyncs += 1
        return self._q, self._v

    def commanded(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        """Record the command just sent (kept only when integrating from the command)."""
        if self.mode is not FeedbackMode.COMMAND:
            return
        if self._q is None:
            self._q, self._v = np.array(q_next, dtype=float), np.array(v_next, dtype=float)
        else:
            assert self._v is not None
            self._q[:] = q_next
            self._v[:] = v_next

    def sync_velocity(self, rows: np.ndarray | None = None) -> np.ndarray | None:
        """The command's velocity becomes the measured one (this cycle's): the controller then
        decelerates from how the robot moves, not from how its command moves. At a Stop this is what
        keeps a blocked robot's command from winding on into the contact; its position, and the press
        it already holds, stay (docs/controller.md, "Priorities": why the position is not synced).

        ``rows`` (k × n, task Jacobian rows at the command's state): only those task velocities take
        the measured ones (the least joint-velocity change that does it); the others keep the
        command's (a compliant axis sliding on a chamfer keeps its push). Returns the synced velocity
        (the command's array), None when there is no command to sync."""
        if self._v is None or self._v_meas is None:
            return None
        if rows is None:
            self._v[:] = self._v_meas
        else:
            dv = self._v_meas - self._v
            self._v += np.linalg.lstsq(rows, rows @ dv, rcond=None)[0]
        return self._v

    def reset(self) -> None:
        """Forget the command: the next cycle integrates from the measurement."""
        self._q = self._v = None
