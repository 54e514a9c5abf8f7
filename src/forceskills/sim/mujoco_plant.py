"""A robot arm in MuJoCo behind the hardware boundary: the shared joint-servo loop and its measurement.

A :class:`MujocoArmPlant` is a :class:`~forceskills.hal.RobotInterface`:

* ``write(q_ref, q̇_ref)`` runs one control period (``period / timestep``
  physics steps) of the inner joint servo on MuJoCo actuators: per arm joint
  a position actuator (``servo_<joint>``, gains Kp, Kd) and a motor
  (``ff_<joint>``) that carries Kd·q̇_ref, the model feed-forward
  M(q)·q̈_ref + C(q, q̇)·q̇ (the plant's own model, once per period; g(q) goes
  through ``actuatorgravcomp``), optionally the joints' known friction
  (viscous and smoothed Coulomb at q̇_ref) and an integral action Ki∫e
  (clamped). The reference over the period is one of two paths
  (:class:`ReferencePath`): a cubic Hermite segment from the joint state the
  servo measures at the period's start to (q_ref, q̇_ref) (an IRC5-like
  servo), or the double integrator from the previous reference with the
  constant acceleration that reaches q̇_ref (a joint impedance fed the
  controller's own path, Franka-like). Reference positions are sampled at
  the start of each physics step (the stiffness acts on the state the step
  integrates from), velocities at its end (``implicitfast`` integrates the
  damping at the new velocity).
* ``read()`` returns the measured joint positions and velocities (white
  noise optional) and the mean motor torque applied over the last period
  (plus white noise), the way a robot's motor-current measurement reports it;
  before the first period, the holding torque.

Physics-side extras (grippers, the true external torque for evaluation) hook
into the loop as per-step callbacks; the plant knows nothing of the
controller or of estimation.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from enum import Enum
from typing import Protocol, Sequence

import mujoco
import numpy as np

from forceskills.compiled import prepare
from forceskills.errors import ConfigError
from forceskills.hal import Health, Measurement
from forceskills.sim import servo_kernels as _k
from forceskills.sim.noise import with_noise

_T = mujoco.mjtTimer
#: MuJoCo's timers of a step's stages (``mj_step`` = forward + integrator; forward = position
#: (kinematics, inertia, collision, constraint rows) + velocity + actuation + constraint solver)
PHYSICS_STAGES: dict[str, mujoco.mjtTimer] = {
    "step": _T.mjTIMER_STEP, "position": _T.mjTIMER_POSITION, "kinematics": _T.mjTIMER_POS_KINEMATICS,
    "inertia": _T.mjTIMER_POS_INERTIA, "collision": _T.mjTIMER_POS_COLLISION,
    "broad_phase": _T.mjTIMER_COL_BROAD, "narrow_phase": _T.mjTIMER_COL_NARROW,
    "constraint_rows": _T.mjTIMER_POS_MAKE, "velocity": _T.mjTIMER_VELOCITY, "actuation": _T.mjTIMER_ACTUATION,
    "constraint_solver": _T.mjTIMER_CONSTRAINT, "integrator": _T.mjTIMER_ADVANCE,
}


class ReferencePath(str, Enum):
    """How the servo interpolates one period of references."""

    #: cubic Hermite from the measured joint state to (q_ref, q̇_ref) (IRC5-like)
    HERMITE_FROM_MEASURED = "hermite_from_measured"
    #: q_prev + q̇_prev s + ½ a s², a = (q̇_ref − q̇_prev)/T, from the previous reference (joint impedance)
    DOUBLE_INTEGRATOR_FROM_REFERENCE = "double_integrator_from_reference"


@dataclass(frozen=True)
class NoiseParams:
    """Measurement noise (white, Gaussian standard deviations)."""

    torque_noise_Nm: float = 0.01
    q_noise_rad: float = 0.0
    v_noise_rad_s: float = 0.0

    def __post_init__(self) -> None:
        for k in ("torque_noise_Nm", "q_noise_rad", "v_noise_rad_s"):
            v = getattr(self, k)
            if not (v >= 0 and math.isfinite(v)):
                raise ConfigError(f"{k} must be a finite value >= 0, got {v}")


@dataclass(frozen=True)
class ServoGains:
    """Per-joint gains and limits of the inner servo (controller joint order)."""

    kp: np.ndarray
    kd: np.ndarray
    tau_max: np.ndarray
    #: integral gain (1/s · Kp units); zero: no integral action
    ki: np.ndarray | None = None
    #: |Ki ∫e| limit (N·m) per joint
    integral_limit: np.ndarray | None = None
    #: known joint friction fed forward at q̇_ref: viscous (N·m·s/rad) and Coulomb (N·m), or None
    viscous_ff: np.ndarray | None = None
    coulomb_ff: np.ndarray | None = None
    #: the model feed-forward M q̈_ref + C q̇ (g always goes through actuatorgravcomp)
    feedforward: bool = True


class StepHook(Protocol):
    """Something that runs inside the servo loop (grippers, the truth's accumulation)."""

    def begin_period(self) -> None: ...

    def before_step(self, dt: float) -> None: ...

    def after_step(self) -> None: ...

    def end_period(self) -> None: ...


class MujocoArmPlant:
    """The arm joints ``joint_names`` of a compiled MuJoCo model, servoed as described above.

    The model must hold, per joint, the actuators ``servo_<joint>`` (position)
    and ``ff_<joint>`` (motor), each group contiguous in joint order. ``q0``
    (and the rest of ``data``) is the caller's to set before the first read."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, joint_names: Sequence[str], period: float,
                 gains: ServoGains, path: ReferencePath, noise: NoiseParams | None = None, seed: int = 0,
                 hooks: Sequence[StepHook] = ()) -> None:
        self.model, self.data = model, data
        m, d = model, data
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        self.n = n
        self.period = float(period)
        dt = float(m.opt.timestep)
        n_sub = self.period / dt
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise ConfigError(f"the control period {self.period} s must be a multiple of the physics step {dt} s")
        self.substeps = N = int(round(n_sub))
        self._dt = dt
        self.path = ReferencePath(path)
        self.noise = noise or NoiseParams()
        self.rng = np.random.default_rng(seed)
        self.hooks: list[StepHook] = list(hooks)
        self.qadr = np.array([m.joint(j).qposadr[0] for j in self.joint_names])
        self.dadr = np.array([m.joint(j).dofadr[0] for j in self.joint_names])
        first, last = self.joint_names[0], self.joint_names[-1]
        self._servo = slice(m.actuator(f"servo_{first}").id, m.actuator(f"servo_{last}").id + 1)
        self._ff = slice(m.actuator(f"ff_{first}").id, m.actuator(f"ff_{last}").id + 1)
        if self._servo.stop - self._servo.start != n or self._ff.stop - self._ff.start != n:
            raise ConfigError("the servo and feed-forward actuators must be contiguous, one per arm joint")
        g = gains
        self.kp, self.kd = np.asarray(g.kp, dtype=float), np.asarray(g.kd, dtype=float)
        self.tau_max = np.asarray(g.tau_max, dtype=float)
        self.gains = g
        self._ki_on = g.ki is not None and bool(np.any(np.asarray(g.ki) != 0.0))
        self._kidt = (np.asarray(g.ki, dtype=float) if g.ki is not None else np.zeros(n)) * dt
        self._ilim = np.asarray(g.integral_limit, dtype=float) if g.integral_limit is not None else np.zeros(n)
        self._nilim = -self._ilim
        self._integral = np.zeros(n)  # Ki ∫ e dt (N·m)
        self._friction_ff = g.viscous_ff is not None or g.coulomb_ff is not None
        self._fl = np.asarray(g.coulomb_ff, dtype=float) if g.coulomb_ff is not None else np.zeros(n)
        self._damp = np.asarray(g.viscous_ff, dtype=float) if g.viscous_ff is not None else np.zeros(n)
        # ---- reference paths over a period
        s = np.arange(N) / N
        T = self.period
        self._hp = np.stack([2 * s**3 - 3 * s**2 + 1, (s**3 - 2 * s**2 + s) * T, -2 * s**3 + 3 * s**2,
                             (s**3 - s**2) * T], axis=1)
        s1 = s + 1.0 / N
        self._hv = np.stack([(6 * s1**2 - 6 * s1) / T, 3 * s1**2 - 4 * s1 + 1, (-6 * s1**2 + 6 * s1) / T,
                             3 * s1**2 - 2 * s1], axis=1)
        self._Q = np.zeros((4, n))
        self._s0 = (np.arange(N) * dt)[:, None]
        self._s1 = self._s0 + dt
        self._half_s0sq = 0.5 * self._s0 * self._s0
        self._qr = np.zeros((N, n))
        self._vr = np.zeros((N, n))
        #: the previous reference (the double-integrator path starts there)
        self.q_ref = np.zeros(n)
        self.v_ref = np.zeros(n)
        # ---- feed-forward and measurement work arrays (the loop allocates nothing)
        self._base = np.zeros((N, n))
        self._fric = np.zeros((N, n))
        self._aff = np.zeros(n)
        self._a_nv = np.zeros(m.nv)
        self._Ma_nv = np.zeros(m.nv)
        self._tff = np.zeros(n)
        #: per physics step: the torque it applied; the velocity at each step's start and at the end
        self._TS = np.zeros((N, n))
        self._VS = np.zeros((N + 1, n))
        self._sat = self.tau_max * (1.0 - 1e-9)
        self._sat_corr = np.zeros(n)
        self._tau_meas = np.zeros(n)
        self._have_tau = False
        self._q_meas = np.zeros(n)
        self._v_meas = np.zeros(n)
        self._nbuf = np.zeros(n)
        self._ctrl_servo = d.ctrl[self._servo]
        self._ctrl_ff = d.ctrl[self._ff]
        # MjData's own (fixed) buffers, fetched once: every attribute access makes a new view
        self._ctrl, self._qpos, self._qvel = d.ctrl, d.qpos, d.qvel
        self._qfrc_act, self._qfrc_bias, self._qfrc_gravcomp = d.qfrc_actuator, d.qfrc_bias, d.qfrc_gravcomp
        self._hermite = self.path is ReferencePath.HERMITE_FROM_MEASURED
        self.measurement = Measurement(q=self._q_meas, v=self._v_meas, tau=self._tau_meas, time=0.0,
                                       health=Health())
        self.time = 0.0
        self.cycles = 0
        self.reads = 0
        #: wall time spent inside read() and write() (s)
        self.wall_time = 0.0
        self._prepare_kernels()

    def _prepare_kernels(self) -> None:
        """Compile :meth:`write`'s kernels for the arguments it passes (``q_ref``, ``v_ref``: the
        previous reference's arrays stand in for the cell's), so that none compiles in the loop."""
        qpos, qvel, qadr, dadr = self._qpos, self._qvel, self.qadr, self.dadr
        q, v, period = self.q_ref, self.v_ref, self.period
        if self._hermite:
            prepare(_k.gather_state, qpos, qvel, qadr, dadr, q, v, self._Q)
            prepare(_k.hermite_terms, self._Q[1], v, period, dadr, self._aff, self._a_nv, self._VS)
        else:
            prepare(_k.double_integrator_terms, q, v, v, period, self._s0, self._half_s0sq, self._s1, qvel, dadr,
                    self._aff, self._a_nv, self._qr, self._vr, self._VS)
        prepare(_k.motor_base, self._vr, self.kd, self.gains.feedforward, self._qfrc_bias,
                self._qfrc_gravcomp, self._Ma_nv, dadr, self._friction_ff, self._fric, self._fl, self._damp,
                self._tff, self._base)
        prepare(_k.servo_command, 0, self._ki_on, qpos, qadr, self._qr, self._base, self._kidt, self._integral,
                self._nilim, self._ilim, self._ctrl, self._servo.start, self._ff.start)
        prepare(_k.after_step, 0, self._qfrc_act, qvel, dadr, self._TS, self._VS)
        prepare(_k.mean_torque, self._TS, self._VS, self.kd, self._sat, self._sat_corr, self._tau_meas)

    # ------------------------------------------------------------ set-up
    def hold_at(self, q: np.ndarray) -> None:
        """Make (q, 0) the servo's reference (call after setting ``data`` to the initial state)."""
        self.q_ref[:] = q
        self.v_ref[:] = 0.0
        self._ctrl_servo[:] = q
        self._ctrl_ff[:] = 0.0

    # ------------------------------------------------------------ the boundary
    def read(self) -> Measurement:
        """Measured q, q̇ (noise optional) and the mean motor torque over the last period (with noise)."""
        t0 = _time.perf_counter()
        d = self.data
        nz = self.noise
        q, v = self._q_meas, self._v_meas
        d.qpos.take(self.qadr, out=q)
        d.qvel.take(self.dadr, out=v)
        if nz.q_noise_rad > 0:
            self.rng.standard_normal(out=self._nbuf)
            self._nbuf *= nz.q_noise_rad
            q += self._nbuf
        if nz.v_noise_rad_s > 0:
            self.rng.standard_normal(out=self._nbuf)
            self._nbuf *= nz.v_noise_rad_s
            v += self._nbuf
        if not self._have_tau:  # before the first period: the holding torque
            d.qfrc_actuator.take(self.dadr, out=self._tau_meas)
        meas = self.measurement
        meas.tau = with_noise(self.rng, self._tau_meas, nz.torque_noise_Nm, self._nbuf)
        meas.time = self.time
        self.reads += 1
        self.wall_time += _time.perf_counter() - t0
        return meas

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """Servo to (q_ref, q̇_ref) over one period (``substeps`` physics steps)."""
        t0 = _time.perf_counter()
        m, d = self.model, self.data
        dadr, qadr = self.dadr, self.qadr
        qr_all, vr_all, a_ff, anv = self._qr, self._vr, self._aff, self._a_nv
        qpos, qvel, qfrc = self._qpos, self._qvel, self._qfrc_act
        VS = self._VS
        if self._hermite:
            # a cubic Hermite segment from the joint state the servo measures now (its own
            # encoders) to (q_ref, q̇_ref); when the controller integrated (34) from the same
            # state this is exactly its double-integrator path, and a_ff its constant u
            Q = self._Q
            _k.gather_state(qpos, qvel, qadr, dadr, q_ref, v_ref, Q)
            np.matmul(self._hp, Q, out=qr_all)
            np.matmul(self._hv, Q, out=vr_all)
            _k.hermite_terms(Q[1], v_ref, self.period, dadr, a_ff, anv, VS)  # VS[0]: q̇ at the period's start
        else:
            # q_ref(s) = q_k + q̇_k s + ½ a s², q̇_ref(s) = q̇_k + a s, from the previous reference
            _k.double_integrator_terms(self.q_ref, self.v_ref, v_ref, self.period, self._s0, self._half_s0sq,
                                       self._s1, qvel, dadr, a_ff, anv, qr_all, vr_all, VS)
        # motor command per step: Kd q̇_ref + [M(q) a_ff + C(q, q̇) q̇ + friction(q̇_ref)] + Ki∫e;
        # the model terms from the plant's own model, evaluated once per period
        ff = self.gains.feedforward
        fr = self._fric
        if ff:
            mujoco.mj_mulM(m, d, self._Ma_nv, anv)
            if self._friction_ff:  # the smoothed Coulomb term's tanh(q̇_ref / 0.01), NumPy's
                np.divide(vr_all, 0.01, out=fr)
                np.tanh(fr, out=fr)
        _k.motor_base(vr_all, self.kd, ff, self._qfrc_bias, self._qfrc_gravcomp, self._Ma_nv, dadr,
                      self._friction_ff, fr, self._fl, self._damp, self._tff, self._base)
        hooks = self.hooks
        for h in hooks:
            h.begin_period()
        dt = self._dt
        ctrl, servo0, ff0 = self._ctrl, self._servo.start, self._ff.start
        ki_on, kidt, integ = self._ki_on, self._kidt, self._integral
        nilim, ilim, base = self._nilim, self._ilim, self._base
        TS = self._TS
        command, after, step = _k.servo_command, _k.after_step, mujoco.mj_step
        for j in range(self.substeps):
            command(j, ki_on, qpos, qadr, qr_all, base, kidt, integ, nilim, ilim, ctrl, servo0, ff0)
            for h in hooks:
                h.before_step(dt)
            step(m, d)
            after(j, qfrc, qvel, dadr, TS, VS)
            for h in hooks:
                h.after_step()
        self._measure_torque()
        self.q_ref[:] = q_ref
        self.v_ref[:] = v_ref
        self.time += self.period
        self.cycles += 1
        for h in hooks:
            h.end_period()
        self.wall_time += _time.perf_counter() - t0

    def _measure_torque(self) -> None:
        """The torque applied over the period: ``implicitfast`` integrates the servo's damping at
        the new velocity, τ_n = f(q̇_n) − Kd (q̇_{n+1} − q̇_n); summed over the period the
        correction telescopes to −Kd (q̇_end − q̇_start) (a joint clamped at its torque limit has
        no implicit damping term on that step)."""
        _k.mean_torque(self._TS, self._VS, self.kd, self._sat, self._sat_corr, self._tau_meas)
        self._have_tau = True

    def close(self) -> None:
        return None

    # ------------------------------------------------------------ for evaluation
    @property
    def measured_torque(self) -> np.ndarray:
        """Mean actuator torque over the last period (noise-free), N·m."""
        return self._tau_meas

    def true_joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self.qadr].copy(), self.data.qvel[self.dadr].copy()

    def physics_time(self) -> tuple[float, int]:
        """MuJoCo's own step timer: (seconds, steps) so far."""
        t = self.data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)]
        return float(t.duration), int(t.number)

    def physics_stages(self) -> dict[str, float]:
        """MuJoCo's own timers of a step's stages, seconds so far (``PHYSICS_STAGES``: the position
        stage with its kinematics, inertia, collision (broad and narrow phases) and constraint rows;
        velocity, actuation, the constraint solver, the integrator; and the whole step)."""
        timers = self.data.timer
        return {name: float(timers[int(t)].duration) for name, t in PHYSICS_STAGES.items()}

