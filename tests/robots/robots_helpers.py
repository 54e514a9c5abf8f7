"""MuJoCo references for the loader tests, written without the loader's code.

A URDF goes through MuJoCo's own URDF import (every link kept as a body,
geometry dropped: the meshes behind ``package://`` are not installed with
their package paths); an MJCF file is compiled as it is. Joints the loader
locks are set to zero clipped into their range (its documented convention).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from forceskills.robots import RobotModel


def mujoco_model(path: Path) -> mujoco.MjModel:
    if path.suffix.lower() != ".urdf":
        return mujoco.MjModel.from_xml_path(str(path))
    spec = mujoco.MjSpec.from_file(str(path))
    spec.compiler.fusestatic = False
    for g in list(spec.geoms):
        spec.delete(g)
    for m in list(spec.meshes):
        spec.delete(m)
    return spec.compile()


def frame_in_mujoco(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
    if sid >= 0:
        return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    if bid >= 0:
        return d.xpos[bid].copy(), d.xmat[bid].reshape(3, 3).copy()
    return None


def set_mujoco_q(m: mujoco.MjModel, d: mujoco.MjData, robot: RobotModel, q: np.ndarray) -> None:
    d.qpos[:] = m.qpos0
    for j in range(m.njnt):
        if int(m.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-math.inf, math.inf)
            d.qpos[m.jnt_qposadr[j]] = min(max(0.0, lo), hi)
    for name, val in zip(robot.joint_names, q):
        d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = val
    mujoco.mj_kinematics(m, d)


def fk_errors(robot: RobotModel, path: Path, n: int = 20, seed: int = 0,
              frames: list[str] | None = None) -> tuple[float, float, int]:
    """Largest position (m) and rotation-matrix-entry difference between the
    loaded model and MuJoCo over ``n`` random configurations, on every frame
    both have (or ``frames``); also how many frames were compared."""
    m = mujoco_model(path)
    d = mujoco.MjData(m)
    names = frames or [f for f in robot.frames if frame_in_mujoco(m, d, f) is not None]
    rng = np.random.default_rng(seed)
    dp = dr = 0.0
    for _ in range(n):
        q = robot.random_configuration(rng)
        set_mujoco_q(m, d, robot, q)
        for f in names:
            ref = frame_in_mujoco(m, d, f)
            assert ref is not None, f
            T = robot.frame_pose(q, f)
            dp = max(dp, float(np.abs(T[:3, 3] - ref[0]).max()))
            dr = max(dr, float(np.abs(T[:3, :3] - ref[1]).max()))
    return dp, dr, len(names)


def urdf_limits(path: Path) -> tuple[dict[str, float], dict[str, float]]:
    """``<limit velocity>`` and ``<limit effort>`` of the movable joints, read with ElementTree."""
    v, e = {}, {}
    for j in ET.parse(path).getroot().iter("joint"):
        lim = j.find("limit")
        if j.get("type") in ("revolute", "continuous", "prismatic") and lim is not None:
            v[j.get("name")] = float(lim.get("velocity"))
            e[j.get("name")] = float(lim.get("effort"))
    return v, e
