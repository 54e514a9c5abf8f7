"""Loading robots: the shipped ones by name, any other MJCF or URDF by path.

The shipped robots are data, not code: the YuMi is the project's own MJCF
(``robots/data/yumi.xml``, written from the published kinematics, see
``docs/yumi_model.md``), the Panda comes from the ``example-robot-data``
package. Velocity and acceleration limits that a description file cannot
carry live in :data:`SHIPPED` below, each with its source.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin

from forceskills.errors import RobotModelError
from forceskills.robots.model import ArmGroup, RobotModel

DATA_DIR = Path(__file__).parent / "data"
#: Fallback limits for a description file that carries none (documented in docs/robots.md).
DEFAULT_V_MAX = 2.0  # rad/s or m/s
DEFAULT_A_MAX = 10.0  # rad/s^2 or m/s^2


@dataclass(frozen=True)
class RobotSpec:
    """What the loader needs to know of a shipped robot beyond its description file."""

    name: str
    description: str
    path: Callable[[], Path]
    groups: dict[str, ArmGroup]
    #: joints of the description that are never controlled (grippers)
    uncontrolled: Callable[[str], bool]
    #: per-joint limits keyed by joint name (velocity rad/s, acceleration rad/s^2)
    v_max: dict[str, float]
    a_max: dict[str, float]
    limit_notes: str
    #: extra frames (name, parent frame, 4x4 placement) added to the model
    extra_frames: tuple[tuple[str, str, np.ndarray], ...] = ()


def _deg(x: float) -> float:
    return x * math.pi / 180.0


_YUMI_CHAIN = ("1", "2", "7", "3", "4", "5", "6")
_YUMI_SPEED_DEG = {"1": 180.0, "2": 180.0, "7": 180.0, "3": 180.0, "4": 400.0, "5": 400.0, "6": 400.0}


def _yumi_joints(side: str) -> tuple[str, ...]:
    return tuple(f"yumi_joint_{a}_{side}" for a in _YUMI_CHAIN)


def _yumi_limits() -> tuple[dict[str, float], dict[str, float]]:
    v: dict[str, float] = {}
    a: dict[str, float] = {}
    for side in ("l", "r"):
        for axis in _YUMI_CHAIN:
            name = f"yumi_joint_{axis}_{side}"
            v[name] = _deg(_YUMI_SPEED_DEG[axis])
            # ABB publishes no joint acceleration limits: 4 x the speed limit,
            # i.e. full speed in 0.25 s (docs/robots.md derives the choice).
            a[name] = 4.0 * v[name]
    return v, a


def _panda_urdf() -> Path:
    for base in sys.path:
        p = Path(base) / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
        if p.is_file():
            return p
    raise RobotModelError(
        "the Panda description comes from the 'example-robot-data' package, which is not installed"
    )


_PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
# Franka's published joint acceleration limits (rad/s^2); velocities come from the URDF.
_PANDA_A_MAX = dict(zip(_PANDA_JOINTS, (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)))
_PANDA_V_MAX = dict(zip(_PANDA_JOINTS, (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)))

_yv, _ya = _yumi_limits()
SHIPPED: dict[str, RobotSpec] = {
    "yumi": RobotSpec(
        name="yumi",
        description="ABB YuMi IRB 14000, dual arm, 2 x 7 joints (project MJCF)",
        path=lambda: DATA_DIR / "yumi.xml",
        groups={
            "left": ArmGroup("left", _yumi_joints("l"), "tcp_left"),
            "right": ArmGroup("right", _yumi_joints("r"), "tcp_right"),
        },
        uncontrolled=lambda n: "gripper" in n,
        v_max=_yv,
        a_max=_ya,
        limit_notes="speeds: ABB product specification; accelerations: 4 x speed (ABB publishes none)",
    ),
    "panda": RobotSpec(
        name="panda",
        description="Franka Emika Panda, 7 joints (example-robot-data URDF)",
        path=_panda_urdf,
        groups={"arm": ArmGroup("arm", _PANDA_JOINTS, "tcp")},
        uncontrolled=lambda n: "finger" in n,
        v_max=_PANDA_V_MAX,
        a_max=_PANDA_A_MAX,
        limit_notes="speeds: URDF; accelerations: Franka's published limits",
        extra_frames=(("tcp", "panda_hand_tcp", np.eye(4)),),
    ),
}


def _build_full_model(path: Path) -> pin.Model:
    suffix = path.suffix.lower()
    try:
        if suffix in (".xml", ".mjcf"):
            return pin.buildModelFromMJCF(str(path))
        if suffix == ".urdf":
            return pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise RobotModelError(f"cannot load '{path}': {exc}") from None
    raise RobotModelError(f"'{path}': unknown description format (expected .xml/.mjcf or .urdf)")


def _resolve_selection(
    all_joints: Sequence[str],
    groups: dict[str, ArmGroup],
    joints: str | Sequence[str] | None,
    default_uncontrolled: Callable[[str], bool],
    robot: str,
) -> tuple[list[str], dict[str, ArmGroup]]:
    if joints is None:
        selected = [j for j in all_joints if not default_uncontrolled(j)]
        return selected, groups
    if isinstance(joints, str):
        if joints in groups:
            g = groups[joints]
            return list(g.joint_names), {g.name: g}
        if joints in all_joints:
            return [joints], {}
        valid = sorted(groups) + ["a list of joint names"]
        raise RobotModelError(
            f"robot '{robot}' has no joint group '{joints}'; valid selections: {', '.join(valid)}"
        )
    selected = list(joints)
    unknown = [j for j in selected if j not in all_joints]
    if unknown:
        raise RobotModelError(
            f"robot '{robot}' has no joint(s) {', '.join(unknown)}; joints: {', '.join(all_joints)}"
        )
    if len(set(selected)) != len(selected):
        raise RobotModelError(f"joint selection for '{robot}' names a joint twice")
    kept = {k: g for k, g in groups.items() if set(g.joint_names) <= set(selected)}
    return selected, kept


def load_robot(name_or_path: str | os.PathLike[str], joints: str | Sequence[str] | None = None) -> RobotModel:
    """Load a shipped robot by name (``"yumi"``, ``"panda"``) or any MJCF/URDF file.

    ``joints`` selects the controlled joints: ``None`` for all (grippers of the
    shipped robots excluded), a group name (``"left"``/``"right"`` for the
    YuMi), or a list of joint names. The other joints are locked at zero
    (clipped into their limits). Errors are :class:`RobotModelError` with a
    message naming the valid choices.
    """
    spec = SHIPPED.get(str(name_or_path)) if not isinstance(name_or_path, Path) else None
    if spec is not None:
        path = spec.path()
        groups = dict(spec.groups)
        uncontrolled = spec.uncontrolled
        name = spec.name
    else:
        path = Path(name_or_path)
        if not path.exists():
            shipped = ", ".join(sorted(SHIPPED))
            raise RobotModelError(f"no robot '{name_or_path}': not a shipped robot ({shipped}) and no such file")
        groups = {}
        uncontrolled = lambda n: False  # noqa: E731
        name = path.stem
    full = _build_full_model(path)
    for fname, parent, placement in (spec.extra_frames if spec else ()):
        pid = full.getFrameId(parent)
        pf = full.frames[pid]
        full.addFrame(pin.Frame(fname, pf.parentJoint, pid, pf.placement * pin.SE3(placement), pin.FrameType.OP_FRAME))
    all_joints = [full.names[j] for j in range(1, full.njoints)]
    selected, groups = _resolve_selection(all_joints, groups, joints, uncontrolled, name)
    if not selected:
        raise RobotModelError(f"robot '{name}': the joint selection is empty")
    lock_ids = [full.getJointId(j) for j in all_joints if j not in selected]
    q_ref = np.clip(np.zeros(full.nq), full.lowerPositionLimit, full.upperPositionLimit)
    q_ref = np.where(np.isfinite(q_ref), q_ref, 0.0)
    reduced = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    # order of the reduced configuration vector
    red_names = [reduced.names[j] for j in range(1, reduced.njoints)]
    red_names = [n for _, n in sorted(zip([reduced.joints[j].idx_q for j in range(1, reduced.njoints)], red_names))]
    if spec is not None:
        v_max = np.array([spec.v_max.get(j, DEFAULT_V_MAX) for j in red_names])
        a_max = np.array([spec.a_max.get(j, DEFAULT_A_MAX) for j in red_names])
        notes = spec.limit_notes
    else:
        vl = np.array(reduced.velocityLimit, dtype=float)
        ok = np.isfinite(vl) & (vl > 0) & (vl < 1e9)
        v_max = np.where(ok, vl, DEFAULT_V_MAX)
        a_max = np.full(reduced.nq, DEFAULT_A_MAX)
        notes = (
            "speeds: description file" if ok.all() else f"speeds: description file where given, else {DEFAULT_V_MAX}"
        ) + f"; accelerations: default {DEFAULT_A_MAX} (the file carries none)"
    # infinite position limits (continuous joints) are kept as large finite ones
    lo = np.array(reduced.lowerPositionLimit)
    hi = np.array(reduced.upperPositionLimit)
    bad = ~np.isfinite(lo) | ~np.isfinite(hi) | (lo >= hi)
    if bad.any():
        lo[bad], hi[bad] = -1e3, 1e3
        reduced.lowerPositionLimit = lo
        reduced.upperPositionLimit = hi
    return RobotModel(
        name=name,
        model=reduced,
        v_max=v_max,
        a_max=a_max,
        mjcf_path=path if path.suffix.lower() in (".xml", ".mjcf") else None,
        urdf_path=path if path.suffix.lower() == ".urdf" else None,
        groups=groups,
        limit_notes=notes,
    )
