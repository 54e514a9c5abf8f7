"""What a program needs from a cell: the port the skill executor owns.

The executor and the skills talk to a cell only through :class:`CellPort`.
``forceskills.runtime.Cell`` implements it for every robot (simulated
plants and drivers alike), so the same program runs on every cell.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from forceskills.control.controller import ReactiveForceController
    from forceskills.hal import PosePending


@runtime_checkable
class CellPort(Protocol):
    """A robot with its controller, seen by a program."""

    controller: "ReactiveForceController"
    #: the control period (s) and the cell's clock (s)
    ts: float
    time: float

    @property
    def has_wrench(self) -> bool:
        """False when the cell has no wrench at all (programs with force guards or F/A axes are refused)."""
        ...

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇) the controller integrates from and the wrench µ per controller axis."""
        ...

    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        """Send the joint references and advance one control period."""
        ...

    def set_gripper(self, name: str, closed: bool) -> None: ...

    def gripper_busy(self, name: str) -> bool: ...

    def named_pose(self, name: str) -> "dict[str, float] | None | PosePending":
        """The pose ``name`` from the cell, None when it has none, or ``POSE_PENDING`` (asked, no
        answer yet: the executor asks again next cycle while the state holds)."""
        ...

    # ---- fail safe (``docs/safety.md``): what the cell judged of this cycle's sample
    @property
    def fault(self) -> object:
        """A fault that ends the program (falsy while there is none)."""
        ...

    @property
    def fault_detail(self) -> str: ...

    @property
    def holding(self) -> bool:
        """This cycle's sample was bad: call :meth:`hold` instead of stepping the controller."""
        ...

    @property
    def wrench_known(self) -> bool:
        """This cycle's wrench is plausible (guards on it may fire, A/F axes may move)."""
        ...

    def hold(self) -> bool:
        """Command this cycle without the controller: brake from the last command sent."""
        ...
