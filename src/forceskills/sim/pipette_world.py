"""What the pipette cell knows of its scene: named poses, the camera's look-and-move, the parts' truth.

:class:`PipetteWorld` is the cell's :class:`~forceskills.hal.PoseSource`:
poses derived from the scene in the ``rel`` task coordinates (follower TCP
in the leader frame, SI units), computed on the controller's robot model at
the *measured* joint state (the controller's view, as a real cell's
calibration would give them). The cap's bayonet angle comes from the
``fixture_top`` camera when rendering works ("look", the red marker on the
cap's plate), else from the scene state; the method used and its error go to
``info``. The true part poses, the cap's angle on the body and the bayonet
spring's force are for evaluation only.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
import pinocchio as pin

from forceskills.robots.model import RobotModel
from forceskills.sim import pipette_scene as ps
from forceskills.sim.grasping import WeldGrippers
from forceskills.sim.mujoco_plant import MujocoArmPlant
from forceskills.sim.rendering import RenderingUnavailable, SceneCamera
from forceskills.tasks.euler import euler_to_matrix
from forceskills.tasks.pose import COMPONENTS


class PipetteWorld:
    """Named poses and scene queries of the YuMi pipette cell.

    ``robot``: the controller's model (frames at the measured q); ``offsets``:
    the ``--set`` approach offsets (mm, deg); ``look``: ``auto`` (camera when
    rendering works, else the scene state), ``camera`` or ``state``."""

    def __init__(self, scene: ps.SceneBuild, plant: MujocoArmPlant, grippers: WeldGrippers, robot: RobotModel,
                 camera: SceneCamera, offsets: Mapping[str, float] | None = None, look: str = "auto") -> None:
        self.scene = scene
        self.plant = plant
        self.grippers = grippers
        self.robot = robot
        self.camera = camera
        self.offsets = {k: float(v) for k, v in (offsets or {}).items()}
        self.look = look
        self.model, self.data = plant.model, plant.data
        self._part_body = grippers.part_body
        m = self.model
        has_cap = "cap" in self._part_body
        self._spring_q = m.joint("cap_spring").qposadr[0] if has_cap else -1
        self._spring_k = float(m.jnt_stiffness[m.joint("cap_spring").id]) if has_cap else 0.0
        self._pose_data = robot.model.createData()  # the controller's view, on its own workspace
        self._Rt, self._dp, self._offset = np.zeros((3, 3)), np.zeros(3), np.zeros(3)
        self._xmat, self._xpos, self._qpos = self.data.xmat, self.data.xpos, self.data.qpos  # MjData's own buffers
        self._grasp_yaw_plan: float | None = None
        self._look_yaw: float | None = None
        self._cap_in_tcp: float | None = None  # γ: cap yaw relative to the grasping TCP (look and move)
        self.info: dict[str, Any] = {"look_and_move": None}
        grippers.on_grasp.append(self._on_grasp)
        grippers.on_release.append(self._on_release)

    # ------------------------------------------------------------ truth (evaluation only)
    def spring_force(self) -> float:
        """Force in the bayonet's spring (N, positive when the cap is pressed on the body)."""
        return self._spring_k * float(self._qpos[self._spring_q])

    def cap_angle_deg(self) -> float:
        """True bayonet angle (deg): where the body's pins sit in the cap's slots,
        0 at the slot entries, ``stop_angle_deg`` (30) at the slot ends (mod 180°)."""
        d = self.data
        R = d.xmat[self._part_body["cap"]].reshape(3, 3).T @ d.xmat[self._part_body["body"]].reshape(3, 3)
        a = math.atan2(R[1, 0], R[0, 0])
        return math.degrees((a + 0.5 * math.pi) % math.pi - 0.5 * math.pi)

    def part_offset(self, part: str, base: str) -> np.ndarray:
        """True position of ``part``'s origin in ``base``'s body frame (m; the world's own array: copy
        to keep): ``part_pose(base).rotation.T @ (part_pose(part).translation − part_pose(base).translation)``
        to the bit (the same product on the same C-ordered Rᵀ), without the two poses."""
        pb, xpos = self._part_body, self._xpos
        b = pb[base]
        np.copyto(self._Rt, self._xmat[b].reshape(3, 3).T)
        np.subtract(xpos[pb[part]], xpos[b], out=self._dp)
        return np.matmul(self._Rt, self._dp, out=self._offset)

    def part_pose(self, part: str) -> pin.SE3:
        """True world pose of a part (body frame of ``pipette_scene``)."""
        b = self._part_body[part]
        return pin.SE3(self.data.xmat[b].reshape(3, 3).copy(), self.data.xpos[b].copy())

    # ------------------------------------------------------------ the controller's view
    def _frame_pose(self, frame: str) -> pin.SE3:
        """Pose of a controller-model frame at the measured q (before the first read: the true q)."""
        model, data = self.robot.model, self._pose_data
        q = self.plant.measurement.q if self.plant.reads else self.data.qpos[self.plant.qadr].copy()
        pin.framesForwardKinematics(model, data, q)
        return pin.SE3(data.oMf[model.getFrameId(frame)])

    def _leader_frame_pose(self) -> pin.SE3:
        return self._frame_pose(ps.LEADER_FRAME)

    def _follower_pose(self) -> pin.SE3:
        return self._frame_pose(ps.FOLLOWER_FRAME)

    @staticmethod
    def _as_axes(prefix: str, v: np.ndarray) -> dict[str, float]:
        return {f"{prefix}.{c}": float(x) for c, x in zip(COMPONENTS, v)}

    def _off(self, v: np.ndarray, pivot: float, psi: bool = False) -> np.ndarray:
        """Apply the ``--set`` offsets to a nominal rel pose: x/y in the leader
        frame; φ, θ as a rotation Rx(φ)Ry(θ) of the follower about the held
        part's working point (its tip, ``pivot`` m along the follower z), so
        that a tilt does not also shift the tip; ψ about the follower's z."""
        o = self.offsets
        phi = math.radians(o.get("phi_offset_deg", 0.0))
        theta = math.radians(o.get("theta_offset_deg", 0.0))
        T = ps.rel_pose_to_se3(v)
        if phi or theta:
            to_tip = pin.SE3(np.eye(3), np.array([0.0, 0.0, pivot]))
            T = T * to_tip * pin.SE3(euler_to_matrix(phi, theta, 0.0), np.zeros(3)) * to_tip.inverse()
        out = ps.se3_to_rel_pose(T)
        out[0] += o.get("x_offset_mm", 0.0) * 1e-3
        out[1] += o.get("y_offset_mm", 0.0) * 1e-3
        if psi:
            out[5] += math.radians(o.get("psi_offset_deg", 0.0))
        return out

    # ------------------------------------------------------------ look and move
    def look_cap(self) -> float:
        """'Look': the cap's bayonet angle (yaw of its slot entry about world z, rad).

        From the ``fixture_top`` camera image when rendering works (the red
        marker on the cap's plate), else from the scene state. The method
        used and its error against the true yaw go to ``info``.
        """
        true = self._cap_world_yaw()
        method = "scene_state"
        est = true
        if self.look in ("auto", "camera"):
            try:
                est = self._cap_yaw_from_camera()
                method = "camera"
            except RenderingUnavailable as exc:
                if self.look == "camera":
                    raise
                self.info["look_fallback_reason"] = str(exc)
                if self.camera.error:
                    self.info["rendering"] = self.camera.error
        err = math.degrees(math.atan2(math.sin(est - true), math.cos(est - true)))
        self.info["look_and_move"] = method
        self.info["look_error_deg"] = err
        self.info["cap_yaw_measured_deg"] = math.degrees(est)
        return est

    def _cap_world_yaw(self) -> float:
        R = self.data.xmat[self._part_body["cap"]].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    def _cap_yaw_from_camera(self) -> float:
        img = self.camera.grab_frame("fixture_top", 480, 480)
        m, d = self.model, self.data
        cam = m.camera("fixture_top").id
        rgb = img.astype(np.int16)
        r_, g_, b_ = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        # chromaticity, robust to shading and shadows: the marker is red with equal
        # green and blue; the cap's orange has green well above blue
        tot = r_ + g_ + b_ + 1
        red = (r_ > 40) & (r_ * 100 > 55 * tot) & (np.abs(g_ - b_) * 100 < 15 * r_)
        if red.sum() < 4:
            raise RenderingUnavailable("look and move: the cap marker is not visible in the fixture camera")
        ys, xs = np.nonzero(red)
        h, w = red.shape
        u, vv = xs.mean() + 0.5, ys.mean() + 0.5
        fovy = math.radians(float(m.cam_fovy[cam]))
        f = 0.5 * h / math.tan(0.5 * fovy)
        ray_cam = np.array([(u - 0.5 * w) / f, -(vv - 0.5 * h) / f, -1.0])  # camera looks along −z
        Rc = d.cam_xmat[cam].reshape(3, 3)
        ray = Rc @ ray_cam
        pc = d.cam_xpos[cam]
        # intersect with the plate's top plane (known from the fixture: calibrated, not measured)
        g = self.scene.geometry
        z_plane = self.scene.fixture_pos[2] + (g.plate_thickness + 0.4) * ps.MM
        t = (z_plane - pc[2]) / ray[2]
        p = pc + t * ray
        c = self.scene.fixture_pos
        return math.atan2(p[1] - c[1], p[0] - c[0])

    # ------------------------------------------------------------ the pose source
    def named_pose(self, name: str) -> dict[str, float] | None:
        """Scene-derived poses in the ``rel`` task coordinates (follower TCP in
        the leader frame, SI units); ``None`` for an unknown name.

        ``appr_ins`` (with the x/y/φ/θ offsets), ``inserted``, ``ins_retreat``;
        ``cap_pregrasp``, ``cap_grasp``, ``cap_lift`` (the cap on its fixture,
        from the current leader pose and the look; ``cap_grasp_abs`` gives the
        grasp as the absolute follower TCP pose, axes ``follower_abs.*``);
        ``cap_approach``, ``cap_aligned`` (cap above the body, its slots aligned
        with the pins from the look, plus the offsets and ``psi_offset_deg``),
        ``cap_contact``.
        """
        g = self.scene.geometry
        lay = self.scene.layout or ps.CellLayout()
        if name in ("appr_ins", "inserted", "ins_retreat"):
            v = ps.nominal_rel(g, "inserted" if name == "inserted" else "appr_ins", lay)
            if name == "ins_retreat":
                v = ps.nominal_rel(g, "inserted", lay)
                v[2] -= 0.06
            return self._as_axes("rel", self._off(v, g.plunger_tcp * ps.MM) if name == "appr_ins" else v)
        if name in ("cap_pregrasp", "cap_grasp", "cap_lift", "cap_grasp_abs"):
            T = self._cap_grasp_world()
            if name in ("cap_pregrasp", "cap_lift"):
                T = pin.SE3(T.rotation, T.translation + np.array([0, 0, 0.05]))
            if name == "cap_grasp_abs":
                return self._as_axes("follower_abs", ps.se3_to_rel_pose(T))
            rel = self._leader_frame_pose().inverse() * T
            return self._as_axes("rel", ps.se3_to_rel_pose(rel))
        if name in ("cap_approach", "cap_aligned", "cap_contact"):
            psi = self._aligned_psi()
            v = ps.cap_rel_pose(g, name, psi)
            return self._as_axes("rel", self._off(v, g.cap_tip * ps.MM, psi=True) if name != "cap_contact" else v)
        return None

    def _cap_grasp_world(self) -> pin.SE3:
        """Follower TCP pose grasping the cap on the fixture, TCP x along the slot entry.

        The look is static: taken once (the first cap pose asked for, before
        the follower hovers over the fixture and hides the cap from the camera)
        and reused until the cap is put down."""
        if self._look_yaw is None:
            self._look_yaw = self.look_cap()
        yaw = self._look_yaw
        g = self.scene.geometry
        c = self.scene.fixture_pos
        p_cap = c - np.array([0.0, 0.0, g.plate_bottom * ps.MM])
        # of the two equivalent entries (0, π) take the one nearer the follower's current yaw
        Rf = self._follower_pose().rotation
        cur = math.atan2(Rf[1, 0], Rf[0, 0])
        if abs(math.atan2(math.sin(yaw + math.pi - cur), math.cos(yaw + math.pi - cur))) < abs(
                math.atan2(math.sin(yaw - cur), math.cos(yaw - cur))):
            yaw += math.pi
        self._grasp_yaw_plan = yaw
        T_cap = pin.SE3(ps.rz(yaw), p_cap)
        return T_cap * ps.cap_to_tcp(g, 0.0)

    def _aligned_psi(self) -> float:
        """ψ of the rel task that aligns the cap's slot entries with the pins.

        ψ = −γ (mod π), γ the cap's yaw relative to the TCP: from the look
        (camera) and the TCP pose at the grasp when the cap was grasped in this
        run, from the scene state otherwise (the cap in the hand is not
        visible to the fixed cameras)."""
        if self._cap_in_tcp is None:
            self._cap_in_tcp = self._gamma_from_state()
            if self.info.get("look_and_move") is None:
                self.info["look_and_move"] = "scene_state"
                self.info["look_fallback_reason"] = "cap already in the hand: not visible to the fixed cameras"
        gam = self._cap_in_tcp
        psi = -gam
        psi = math.atan2(math.sin(psi), math.cos(psi))
        if psi > 0.5 * math.pi:
            psi -= math.pi
        elif psi < -0.5 * math.pi:
            psi += math.pi
        return psi

    def _gamma_from_state(self) -> float:
        """γ with Rz(γ)·diag(1,−1,−1) = R_capᵀ R_tcp (true poses)."""
        d = self.data
        Rc = d.xmat[self._part_body["cap"]].reshape(3, 3)
        sid = self.model.site(ps.FOLLOWER_FRAME).id
        Rt = d.site_xmat[sid].reshape(3, 3)
        Rz = Rc.T @ Rt @ ps.R_PART_TCP
        return math.atan2(Rz[1, 0], Rz[0, 0])

    def _on_grasp(self, side: str, part: str) -> None:
        """After a cap grasp planned by the look: γ from the look and the measured TCP pose."""
        if part != "cap" or side != "right":
            return
        yaw = self._grasp_yaw_plan
        if yaw is None or self.info.get("look_and_move") != "camera":
            self._cap_in_tcp = self._gamma_from_state()
            self.info["look_and_move"] = "scene_state"
            return
        Rt = self._follower_pose().rotation
        Rz = ps.rz(yaw).T @ Rt @ ps.R_PART_TCP
        self._cap_in_tcp = math.atan2(Rz[1, 0], Rz[0, 0])

    def _on_release(self, side: str, part: str) -> None:
        if part == "cap":
            # the cap is put down somewhere: the next cap pose needs a new look (until
            # then cap_lift and the like are planned from the look taken before the grasp)
            self._look_yaw = None
