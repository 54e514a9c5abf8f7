"""The check at load: the controller's model places every frame where MuJoCo does.

A few configurations of the controlled joints (the locked ones at the
values the loader locked them at) go through Pinocchio's forward kinematics
and MuJoCo's ``mj_kinematics``; every frame the two share (a body, a site)
must agree to :data:`TOLERANCE` in position (m) and rotation (matrix
entries). A file the loader cannot reproduce is refused instead of being
controlled with wrong frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from forceskills.errors import RobotModelError

TOLERANCE = 1e-9
N_RANDOM = 3


def check_configurations(q_min: np.ndarray, q_max: np.ndarray, n_random: int = N_RANDOM) -> list[np.ndarray]:
    """Zero (clipped into the limits) and ``n_random`` seeded draws inside the
    limits (within ±pi for unbounded joints)."""
    lo = np.maximum(q_min, -np.pi)
    hi = np.minimum(q_max, np.pi)
    hi = np.where(hi < lo, lo, hi)
    rng = np.random.default_rng(20240613)
    return [np.clip(np.zeros_like(q_min), q_min, q_max)] + [rng.uniform(lo, hi) for _ in range(n_random)]


def shared_frames(model: pin.Model, m: mujoco.MjModel, site_ids: Mapping[str, int] | None = None,
                  body_ids: Mapping[str, int] | None = None) -> list[tuple[int, str, int]]:
    """(Pinocchio frame id, "body" or "site", MuJoCo id) of the frames both models have:
    BODY frames and sites, by name unless ``body_ids``/``site_ids`` map them
    (an unnamed MuJoCo body or site has a made-up name in the model)."""
    out: list[tuple[int, str, int]] = []
    for fid, f in enumerate(model.frames):
        if f.type == pin.FrameType.BODY:
            bid = body_ids.get(f.name, -1) if body_ids is not None else mujoco.mj_name2id(
                m, mujoco.mjtObj.mjOBJ_BODY, f.name)
            if bid >= 0:
                out.append((fid, "body", bid))
        elif f.type == pin.FrameType.OP_FRAME:
            sid = site_ids.get(f.name, -1) if site_ids is not None else mujoco.mj_name2id(
                m, mujoco.mjtObj.mjOBJ_SITE, f.name)
            if sid >= 0:
                out.append((fid, "site", sid))
    return out


def check_against_mujoco(path: Path, model: pin.Model, joint_names: tuple[str, ...], m: mujoco.MjModel,
                         qpos_of: Mapping[str, int], locked: Mapping[str, float],
                         frames: list[tuple[int, str, int]], configurations: list[np.ndarray]) -> float:
    """Largest disagreement (m or rotation-matrix entry) over ``configurations``;
    raises :class:`RobotModelError` naming the frame when it exceeds :data:`TOLERANCE`."""
    if not frames:
        raise RobotModelError(f"cannot load '{path}': no frame of the loaded model is a MuJoCo body or site, so the "
                              "kinematics cannot be checked; load it with check=False to skip the check")
    d = mujoco.MjData(m)
    data = model.createData()
    adr = np.array([qpos_of[j] for j in joint_names], dtype=int)
    worst = 0.0
    for q in configurations:
        d.qpos[:] = m.qpos0
        for j, val in locked.items():
            d.qpos[qpos_of[j]] = val
        d.qpos[adr] = q
        mujoco.mj_kinematics(m, d)
        pin.framesForwardKinematics(model, data, q)
        for fid, kind, i in frames:
            if kind == "body":
                p, R = d.xpos[i], d.xmat[i].reshape(3, 3)
            else:
                p, R = d.site_xpos[i], d.site_xmat[i].reshape(3, 3)
            T = data.oMf[fid]
            dp = float(np.abs(T.translation - p).max())
            dr = float(np.abs(T.rotation - R).max())
            worst = max(worst, dp, dr)
            if dp > TOLERANCE or dr > TOLERANCE:
                qtxt = ", ".join(f"{j}={v:.4g}" for j, v in zip(joint_names, q))
                raise RobotModelError(
                    f"cannot load '{path}': the loaded model and MuJoCo disagree on frame "
                    f"'{model.frames[fid].name}' by "
                    f"{dp:.3g} m and {dr:.3g} in rotation at {qtxt or 'the reference pose'}: this file uses a "
                    "construct the loader does not reproduce; report it with the file (check=False loads it "
                    "unchecked)")
    return worst
