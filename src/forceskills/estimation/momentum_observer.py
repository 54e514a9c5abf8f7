"""Generalized-momentum observer, paper eqs. (42)-(43) (De Luca et al. [16]).

Rigid-body dynamics of the n controlled joints, with τ the motor torque, τ_f
the joint friction and τ_ext the torque of the external wrenches::

    M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇) = τ + τ_ext

With p = M q̇ and Ṁ = C + Cᵀ this is ṗ = τ + Cᵀq̇ − γ + τ_ext, γ = g + τ_f
(the paper's γ "contains gravity and friction"). The residual

    r = K_R [ p − p(0) − ∫ (τ + Cᵀ q̇ − γ + r) dt ]                  (42)

then obeys ṙ = K_R (τ_ext − r)                                       (43)

a first-order low pass of the external torque with bandwidth K_R (diagonal,
1/s), without joint accelerations.

Discretisation (``method="exact"``, the default). Between two samples
t_k, t_{k+1} = t_k + Δt the momentum balance gives the mean external torque

    τ̂_ext,k = (p_{k+1} − p_k)/Δt − τ̄_k − ½[(Cᵀq̇ − γ)_k + (Cᵀq̇ − γ)_{k+1}]

(τ̄_k: the mean motor torque over the interval, as the cell reports it; the
model terms by the trapezoidal rule), and (43) is integrated exactly under a
zero-order hold of τ̂_ext,k:

    r_{k+1} = e^{−K_R Δt} r_k + (1 − e^{−K_R Δt}) τ̂_ext,k

This is stable for every K_R Δt > 0. ``method="euler"`` is the literal
rectangle rule of (42), r_{k+1} = r_k + K_R [(p_{k+1} − p_k) − Δt (τ̄_k + … − r_k)],
i.e. the same recursion with e^{−K_RΔt} replaced by 1 − K_RΔt (stable for
K_RΔt < 2). For a constant τ_ext both converge to it; the step response is
r_k = (1 − λ^k) τ_ext with λ = e^{−K_RΔt} (resp. 1 − K_RΔt).

The model is the controller's :class:`~forceskills.robots.model.RobotModel`
(Pinocchio: M by CRBA, C by ``computeCoriolisMatrix``, g); two optional known
terms complete it: a joint friction model (:class:`FrictionModel`, part of γ)
and the reflected motor inertia ``armature`` (added to the diagonal of M, as
an identified dynamic model of a geared robot would).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forceskills.compiled import prepare
from forceskills.errors import ConfigError
from forceskills.estimation import observer_kernels as _k
from forceskills.robots.model import RobotModel


@dataclass
class FrictionModel:
    """Known joint friction τ_f = D q̇ + F_c tanh(q̇ / v_eps) (part of γ in (42)), and what it cannot know.

    ``viscous`` D (N·m·s/rad) and ``coulomb`` F_c (N·m) per joint; the sign
    function is smoothed over ``v_eps`` (rad/s), so that at rest the model
    gives no friction.

    ``static``: the bound S (N·m per joint) of the friction the model cannot
    predict. A joint at rest holds any torque up to its static friction, in
    either direction, and so does a joint whose friction is a constraint
    (MuJoCo's ``frictionloss``: a force anywhere in ±F_c that the solver
    chooses, not a function of q̇). With ``static`` set, the observer's output
    is the smallest external torque consistent with the measurement and that
    bound, r_ext = r − clip(r, −b, b) per joint (a dead zone), with the bound
    b = S (1 − |tanh(q̇/v_eps)|) where the Coulomb term models the moving
    joint (``coulomb`` > 0), else b = S: friction is then never read as
    contact, and a contact's torque is read less by at most b
    (``docs/robots.md``).
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    v_eps: float = 0.01
    static: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.viscous = np.asarray(self.viscous, dtype=float).copy()
        self.coulomb = np.asarray(self.coulomb, dtype=float).copy()
        if self.viscous.shape != self.coulomb.shape or self.viscous.ndim != 1:
            raise ConfigError("friction model: viscous and coulomb must be 1-D arrays of equal length")
        if not (np.all(np.isfinite(self.viscous)) and np.all(np.isfinite(self.coulomb))
                and isinstance(self.v_eps, (int, float, np.integer, np.floating))
                and not isinstance(self.v_eps, bool) and math.isfinite(self.v_eps)):
            raise ConfigError("friction model coefficients and v_eps must be finite numbers")
        if np.any(self.viscous < 0) or np.any(self.coulomb < 0) or not self.v_eps > 0:
            raise ConfigError("friction model coefficients must be >= 0 and v_eps > 0")
        if self.static is not None:
            self.static = np.asarray(self.static, dtype=float).copy()
            if self.static.shape != self.viscous.shape or np.any(~np.isfinite(self.static)) \
                    or np.any(self.static < 0):
                raise ConfigError("friction model: static needs one finite value >= 0 per joint")
        self._tmp = np.zeros_like(self.viscous)
        #: joints without a Coulomb term: their whole static bound is unexplained at any speed
        self._unmodelled = self.coulomb <= 0

    def torque(self, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """τ_f(q̇) into ``out`` (no allocation)."""
        np.divide(v, self.v_eps, out=self._tmp)
        np.tanh(self._tmp, out=self._tmp)
        np.multiply(self.coulomb, self._tmp, out=out)
        np.multiply(self.viscous, v, out=self._tmp)
        out += self._tmp
        return out

    def unexplained(self, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The bound b(q̇) of the friction the model does not predict (N·m per joint, into ``out``)."""
        if self.static is None:
            out[:] = 0.0
            return out
        np.divide(v, self.v_eps, out=self._tmp)
        np.tanh(self._tmp, out=self._tmp)
        np.abs(self._tmp, out=self._tmp)
        np.subtract(1.0, self._tmp, out=self._tmp)
        np.multiply(self.static, self._tmp, out=out)
        np.copyto(out, self.static, where=self._unmodelled)
        return out

    def dead_zone(self, r: np.ndarray, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """r − clip(r, −b, b), b = :meth:`unexplained` (q̇), into ``out``."""
        b = self.unexplained(v, out)
        np.negative(b, out=self._tmp)
        np.clip(r, self._tmp, b, out=self._tmp)
        np.subtract(r, self._tmp, out=out)
        return out


class MomentumObserver:
    """Residual r ≈ τ_ext of the generalized-momentum observer (42)-(43).

    ``gain``: K_R, a scalar or one value per joint (1/s), the bandwidth of (43).
    ``friction``: optional known friction model (γ = g + τ_f); ``armature``:
    optional reflected rotor inertia per joint (kg·m², added to diag M).

    Per control cycle call :meth:`update` with the measured q, q̇ at the new
    sample and the (mean) measured motor torque since the previous one. All
    work arrays are preallocated; Pinocchio's Python bindings still return
    fresh arrays for M, C and g (three small allocations per call).
    """

    def __init__(
        self,
        robot: RobotModel,
        gain: float | np.ndarray = 50.0,
        friction: FrictionModel | None = None,
        armature: np.ndarray | None = None,
        method: str = "exact",
    ) -> None:
        n = robot.nq
        self.robot = robot
        self.n = n
        self._model = robot.model
        self._data = robot.model.createData()  # own workspace: never disturbs the controller's
        k = np.broadcast_to(np.asarray(gain, dtype=float), (n,)).copy()
        if np.any(~np.isfinite(k)) or np.any(k <= 0):
            raise ConfigError(f"observer gain K_R must be positive, got {gain}")
        self.gain = k
        if method not in ("exact", "euler"):
            raise ConfigError(f"observer method must be 'exact' or 'euler', got '{method}'")
        self.method = method
        if friction is not None and friction.viscous.shape != (n,):
            raise ConfigError(f"friction model must have {n} joints")
        self.friction = friction
        a = np.zeros(n) if armature is None else np.asarray(armature, dtype=float).copy()
        if a.shape != (n,) or np.any(a < 0):
            raise ConfigError(f"armature must be {n} values >= 0")
        self.armature = a
        # state and workspace
        self.r = np.zeros(n)
        #: the output: r, or with a friction model's static bound its dead zone (FrictionModel.static)
        self.r_ext = self.r if friction is None or friction.static is None else np.zeros(n)
        self._p = np.zeros(n)
        self._p_prev = np.zeros(n)
        self._beta = np.zeros(n)  # Cᵀq̇ − γ at the current sample
        self._beta_prev = np.zeros(n)
        self._tau_hat = np.zeros(n)
        self._tf = np.zeros(n)
        self._tanh_v = np.zeros(n)
        self._lam = np.ones(n)
        self._one_minus_lam = np.zeros(n)
        self._lam_dt = math.nan
        self.initialized = False
        self.time = 0.0
        # the kernels compiled before any loop, for the arrays _evaluate and update pass (Pinocchio's g
        # among them; a sample's q̇ and τ: float64, contiguous, as the robot boundary's)
        g = pin.computeGeneralizedGravity(self._model, self._data, pin.neutral(self._model))
        tf = self._tf
        prepare(_k.model_terms, self._p, a, self._p, self._beta, g, False, tf, tf, tf, tf)
        if friction is not None:
            prepare(_k.model_terms, self._p, a, self._p, self._beta, g, True, friction.coulomb, self._tanh_v,
                    friction.viscous, tf)
        prepare(_k.residual_step, self._p, self._p_prev, 0.0, self._tau_hat, self._beta, self._beta_prev,
                self._one_minus_lam, self.r, self._tau_hat)

    # ------------------------------------------------------------------ model
    def _evaluate(self, q: np.ndarray, v: np.ndarray, p_out: np.ndarray, beta_out: np.ndarray) -> None:
        """p = (M + A) q̇ and β = Cᵀq̇ − g − τ_f at (q, q̇)."""
        M = pin.crba(self._model, self._data, q)  # symmetric (Pinocchio ≥ 3)
        np.matmul(M, v, out=p_out)
        C = pin.computeCoriolisMatrix(self._model, self._data, q, v)
        np.matmul(C.T, v, out=beta_out)
        g = pin.computeGeneralizedGravity(self._model, self._data, q)
        fm = self.friction
        if fm is None:
            _k.model_terms(p_out, self.armature, v, beta_out, g, False, self._tf, self._tf, self._tf, self._tf)
            return
        tv = self._tanh_v  # the smoothed sign of FrictionModel.torque, NumPy's tanh
        np.divide(v, fm.v_eps, out=tv)
        np.tanh(tv, out=tv)
        _k.model_terms(p_out, self.armature, v, beta_out, g, True, fm.coulomb, tv, fm.viscous, self._tf)

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Start (or restart) the observer at (q, q̇): r = 0, p(0) = M q̇."""
        self._evaluate(np.asarray(q, dtype=float), np.asarray(v, dtype=float), self._p, self._beta)
        self.r[:] = 0.0
        if self.r_ext is not self.r:
            self.r_ext[:] = 0.0
        self.initialized = True
        self.time = 0.0

    def hold(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """Step over an interval whose torques were not measured (a gap in the samples): r keeps its
        value and the next step's Δp starts from the momentum at (q, q̇).

        Over a gap the mean torque of the samples seen is not the torque the robot applied
        (a robot that held its command while the link stalled brakes with torques nobody read),
        and (42) would put that whole error into r, at a weight 1 − e^(−K_R·Δt) near 1 for a
        long gap. Holding r is the estimate's sample-and-hold across the dropout."""
        if not self.initialized:
            self.reset(q, v)
            return self.r_ext
        self._evaluate(q, v, self._p, self._beta)
        self.time += dt
        return self.r_ext

    def _set_lambda(self, dt: float) -> None:
        if dt != self._lam_dt:
            if self.method == "exact":
                np.exp(-self.gain * dt, out=self._lam)
            else:
                np.subtract(1.0, self.gain * dt, out=self._lam)
            np.subtract(1.0, self._lam, out=self._one_minus_lam)
            self._lam_dt = dt

    def update(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float) -> np.ndarray:
        """One observer step; returns :attr:`r_ext` (r, or its friction dead zone; the observer's
        own array: copy to keep).

        ``q``, ``v``: measured joint state at the new sample; ``tau``: measured
        motor torque over the elapsed interval ``dt`` (s). The first call
        after construction only initialises (returns r = 0).
        """
        n = self.r.shape[0]
        shape = (n,)
        if (getattr(q, "shape", None) != shape or getattr(v, "shape", None) != shape
                or getattr(tau, "shape", None) != shape):  # the kernels index n elements of each, unchecked
            raise ConfigError(f"observer of {n} joints: q, v and tau must each be an array of shape ({n},), got "
                              f"{np.shape(q)}, {np.shape(v)}, {np.shape(tau)}")
        if not self.initialized:
            self.reset(q, v)
            return self.r_ext
        if not dt > 0:
            raise ConfigError(f"observer time step must be positive, got {dt}")
        self._p, self._p_prev = self._p_prev, self._p
        self._beta, self._beta_prev = self._beta_prev, self._beta
        self._evaluate(q, v, self._p, self._beta)
        self._set_lambda(dt)
        # τ̂_ext = Δp/Δt − τ̄ − ½(β_k + β_{k+1}); r ← λ r + (1 − λ) τ̂_ext
        _k.residual_step(self._p, self._p_prev, float(dt), tau, self._beta, self._beta_prev, self._one_minus_lam,
                         self.r, self._tau_hat)
        self.time += dt
        if self.r_ext is not self.r:
            self.friction.dead_zone(self.r, v, self.r_ext)  # type: ignore[union-attr]
        return self.r_ext
