"""The paper's experiments on the simulated YuMi (sections 6-8): ``peg-in-hole``, ``cap-rotation``, ``pipette``.

Each runs a shipped ``.task`` program (or ``program=FILE.task``) unchanged on
the MuJoCo pipette cell (``scenarios/cells.py``, ``sim/yumi_pipette.py``): physics at 1 kHz, the
IRC5-like joint servo, the controller at ``rate_hz``, and the wrench
estimated by the momentum observer (42)-(44). The true contact wrench from
MuJoCo is recorded beside the estimate for the metrics only.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from forceskills.errors import ConfigError
from forceskills.scenarios.driver_cells import driver_params
from forceskills.scenarios.registry import Param, RunOptions, Scenario, ScenarioOutcome, register
from forceskills.sim.pipette_parts import CONTACT_MODELS, FAST

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"

PROGRAMS = {
    "peg-in-hole": "plunger_insertion.task",
    "cap-rotation": "cap_rotation.task",
    "pipette": "pipette.task",
}
PHASES = {"peg-in-hole": "insertion", "cap-rotation": "cap", "pipette": "full"}
#: generous limits of simulated time per scenario (the programs' timeouts end earlier)
MAX_TIME = {"peg-in-hole": 20.0, "cap-rotation": 90.0, "pipette": 150.0}

#: state names by role, as the shipped programs spell them (plunger_insertion.task /
#: cap_rotation.task, and pipette.task); a custom program that wants these metrics uses them too
INSERT = ("insert",)
#: the insertion's states that move the plunger in (a resume goes from a stop to one of them)
INSERT_MOVING = ("insert", "seat", "retry")
#: its stopping motions: the paper's (at the expected depth) and the one before it (the chamfer, a jam)
INSERT_STOP = ("stopping", "stop_insertion", "stop", "contact", "ins_contact")
INSERT_BACK_OFF = ("back_off",)
INSERT_RELEASE = ("release", "release_plunger")
SCREW = ("screw",)
SCREW_STOP = ("stopping", "stop_rotation")
SCREW_RELEASE = ("release", "release_cap")
#: the search for the slots' entries when the bayonet is misaligned in psi (before the rotation)
SEARCH = ("search_back", "search_forward", "engage")
#: the entry transient of the force-constrained rotation excluded from the *_settled metrics
ENTRY_S = 0.1
#: the plunger's tip is at the bottom when within this of the bore's depth (mm)...
AT_BOTTOM_MM = 0.2
#: ...and within this of the bore's axis (mm; the clearance is 0.3 mm): a tip that passed the bottom's
#: depth beside the body is not at the bottom (it gave an insertion time and a "bottom impact")
ON_AXIS_MM = 1.0
#: the bottom impact: the force over this long after the tip reaches the bottom (s); the observer
#: (1/K_R = 17 ms) and the stopping motion are over by then, what follows is the press
IMPACT_S = 0.1
#: the residual press: the mean force over this long before the release (s)
PRESS_S = 0.1


def _program_path(name: str, p: dict[str, Any]) -> Path:
    if p.get("program"):
        path = Path(str(p["program"]))
        if not path.exists():
            raise ConfigError(f"program: no such file '{path}'")
        if not path.is_file():  # a FIFO, a device, a directory: the language refuses them too
            raise ConfigError(f"program: '{path}' is not a regular file")
        return path
    path = EXAMPLES / PROGRAMS[name]
    if not path.is_file():
        raise ConfigError(f"the shipped program {path} is missing (run from a source checkout)")
    return path


def _check_program(name: str) -> Callable[[dict[str, Any]], None]:
    """The check of a run's program before anything is built: the file, its text, the overrides."""
    def check(p: dict[str, Any]) -> None:
        from forceskills.skills.language import load_program

        load_program(_program_path(name, p), _overrides(name, p))
    return check


def _overrides(name: str, p: dict[str, Any]) -> dict[str, float]:
    """Scenario keys that set program parameters (SI). On a peg cell (the Panda, any arm from its
    file, franky-sim or a Franka), the shipped insertion's depths are the peg's (its rel.z is 0 at the rim, the
    bore's depth at the bottom)."""
    out: dict[str, float] = {}
    arm_cell = str(p.get("robot", "yumi")) not in ("yumi", *_EGM)  # the YuMi's pipette keeps its depths
    if name == "peg-in-hole" and arm_cell and not p.get("program"):
        from forceskills.sim.panda_peg import PegGeometry

        depth = PegGeometry().bore_depth
        out["ins.z_seat"] = (depth - 6.0) / 1000.0
        out["ins.z_bottom"] = (depth - 1.0) / 1000.0
    if name in ("peg-in-hole", "pipette") and p.get("speed_mm_s") is not None and not p.get("program"):
        out["ins.speed"] = float(p["speed_mm_s"]) / 1000.0
    if name in ("cap-rotation", "pipette") and p.get("switch_force_N") is not None and not p.get("program"):
        out["cap.f_switch"] = float(p["switch_force_N"])
    return out


class _Recorder:
    """Per-cycle time series of the run (the estimate beside the truth), one row per cycle in a
    preallocated table that doubles when full (a few times per run, never per cycle).

    Beside the wrench and the TCP velocity: the controller's rel position, the
    admittance's velocity Δẋ on x and y (13), and from the scene (evaluation
    only) the plunger tip's depth below the rim and its distance from the bore's
    axis (NaN in a scene without them)."""

    NAMES = ("t", "Fx_est_N", "Fy_est_N", "Fz_est_N", "Tz_est_Nm", "Fx_true_N", "Fy_true_N", "Fz_true_N",
             "Tz_true_Nm", "vx_mm_s", "vy_mm_s", "vz_mm_s", "wz_rad_s", "F_bayonet_N",
             "Tphi_est_Nm", "Ttheta_est_Nm", "Tphi_true_Nm", "Ttheta_true_Nm",
             "x_mm", "y_mm", "z_mm", "phi_deg", "theta_deg", "dvx_adm_mm_s", "dvy_adm_mm_s",
             "tip_depth_mm", "tip_lateral_mm", "z_lead_mm")
    #: columns recorded in SI and reported in mm, mm/s or deg
    SCALE = {"vx_mm_s": 1e3, "vy_mm_s": 1e3, "vz_mm_s": 1e3, "x_mm": 1e3, "y_mm": 1e3, "z_mm": 1e3,
             "phi_deg": 180.0 / math.pi, "theta_deg": 180.0 / math.pi, "dvx_adm_mm_s": 1e3, "dvy_adm_mm_s": 1e3,
             "z_lead_mm": 1e3}

    def __init__(self, sim: Any, capacity: int = 4096) -> None:
        self.sim = sim
        c = sim.controller
        self.ix = [c.axis(f"rel.{k}") for k in ("x", "y", "z")]
        self.itz = c.axis("rel.psi")
        self.ia = [c.axis(f"rel.{k}") for k in ("phi", "theta")]
        #: the recorded axes: rel.x, rel.y, rel.z, rel.psi, then rel.phi, rel.theta
        self._axes = np.array(self.ix + [self.itz])
        self._axes_a = np.array(self.ia)
        self._pos = np.array(self.ix + self.ia)
        self._table = np.empty((max(16, int(capacity)), len(self.NAMES)))
        self._n = 0
        self.states: list[str] = []
        self._tip = _insertion_depth_mm(sim.world) is not None

    def __call__(self, info: Any) -> None:
        sim = self.sim
        c = sim.controller
        true = sim.true_wrench()
        if self._n == len(self._table):
            self._table = np.concatenate([self._table, np.empty_like(self._table)])
        row = self._table[self._n]
        axes, iz = self._axes, self.ix[2]
        row[0] = info.t
        info.mu.take(axes, out=row[1:5])
        true.take(axes, out=row[5:9])
        c.xdot.take(axes, out=row[9:13])
        row[13] = sim.world.spring_force()
        info.mu.take(self._axes_a, out=row[14:16])
        true.take(self._axes_a, out=row[16:18])
        c.x.take(self._pos, out=row[18:23])
        dv = c.admittance.dxdot
        row[23] = dv[self.ix[0]]
        row[24] = dv[self.ix[1]]
        tip = _insertion_depth_mm(sim.world) if self._tip else None
        row[25], row[26] = tip if tip is not None else (math.nan, math.nan)
        # the commanded rel.z ahead of the robot's, the task at the true q (evaluated with the true wrench)
        row[27] = c.x[iz] - sim.truth_wrench.workspace.x[iz]
        self._n += 1
        self.states.append(info.state)

    def series(self) -> dict[str, np.ndarray]:
        a = self._table[:self._n]
        out = {n: a[:, i].copy() for i, n in enumerate(self.NAMES)}
        for k, f in self.SCALE.items():
            out[k] *= f
        return out


def _entries(trace: list[dict[str, Any]], states: tuple[str, ...]) -> list[float]:
    return [float(e["t"]) for e in trace if e["state"] in states]


def _insertion_metrics(trace: list[dict[str, Any]], s: dict[str, np.ndarray], states: list[str],
                       success: bool, bottom_mm: float | None = None) -> dict[str, Any]:
    """Metrics of the insertion phase, from the first compliant insertion to the release of the plunger.

    ``insertion_time_s``: until the tip reaches the bottom (within ``AT_BOTTOM_MM`` of ``bottom_mm``,
    the bore's depth, and ``ON_AXIS_MM`` of its axis; the paper's ~1.25 s, its Stopping motion starts
    there; NaN when it never does; stamped at the read that starts the period in which the tip gets
    there: a row's depth is the state after its command, up to one period early); without a depth, until
    the last stop before the release. The true force (norm of the linear wrench) is split at that
    moment: ``misalignment_force_max_N`` before it (the chamfer, the walls, a jam),
    ``bottom_impact_N`` over the ``IMPACT_S`` after it, ``bottom_press_max_N`` from then to the
    release, ``press_at_release_N`` its mean over the last ``PRESS_S`` before the release.
    ``peak_force_N`` is the largest of all."""
    nan = float("nan")
    ins = _entries(trace, INSERT)
    rel = _entries(trace, INSERT_RELEASE)
    screw = _entries(trace, SCREW)
    # inserted: the release of the plunger was reached and the run went on past it
    after = [e for e in trace if rel and e["t"] > rel[0]]
    inserted = bool(rel) and bool(after) and not (after[0]["state"] in ("failed",) and not success)
    t = s["t"]
    t0 = ins[0] if ins else math.inf
    t1 = rel[0] if rel else min(screw) if screw else math.inf
    mask = (t >= t0) & (t < t1) if len(t) else np.zeros(0, dtype=bool)
    f_true = np.stack([s["Fx_true_N"], s["Fy_true_N"], s["Fz_true_N"]], axis=1) if len(t) else np.zeros((0, 3))
    f_est = np.stack([s["Fx_est_N"], s["Fy_est_N"], s["Fz_est_N"]], axis=1) if len(t) else np.zeros((0, 3))
    f_norm = np.linalg.norm(f_true, axis=1)

    def peak(sel: np.ndarray) -> float:
        return float(f_norm[sel].max()) if sel.any() else nan

    # when the tip first reaches the bottom
    t_bottom = nan
    depth = s.get("tip_depth_mm")
    if bottom_mm is not None and depth is not None and mask.any():
        at = mask & (depth >= bottom_mm - AT_BOTTOM_MM)
        lateral = s.get("tip_lateral_mm")
        if lateral is not None:
            at &= lateral <= ON_AXIS_MM
        if at.any():
            t_bottom = float(t[at][0])
    t_ins = nan
    if ins and rel:
        if not math.isnan(t_bottom):
            t_ins = t_bottom - ins[0]
        elif bottom_mm is None or depth is None:
            stop = [e for e in _entries(trace, INSERT_STOP) if e <= rel[0]]
            t_ins = (max(stop) - ins[0]) if stop else nan
    before = mask & (t < t_bottom) if not math.isnan(t_bottom) else mask
    impact = mask & (t >= t_bottom) & (t < t_bottom + IMPACT_S)
    press = mask & (t >= t_bottom + IMPACT_S)
    last = mask & (t >= t1 - PRESS_S) & (t >= t_bottom) if rel and not math.isnan(t_bottom) \
        else np.zeros_like(mask)
    err = f_est[mask] - f_true[mask]
    rmse = float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) if mask.any() else nan
    rmse_z = float(np.sqrt(np.mean(err[:, 2] ** 2))) if mask.any() else nan
    stop_or_back = set(INSERT_STOP) | set(INSERT_BACK_OFF)
    resumes = sum(1 for i, e in enumerate(trace) if e["state"] in INSERT_MOVING and i > 0
                  and trace[i - 1]["state"] in stop_or_back and e["t"] < t1)
    return {"inserted": inserted, "insertion_time_s": t_ins,
            "insertion_phase_s": (t1 - ins[0]) if ins and rel else nan,
            "peak_force_N": peak(mask) if mask.any() else 0.0,
            "misalignment_force_max_N": peak(before), "bottom_impact_N": peak(impact),
            "bottom_press_max_N": peak(press),
            "press_at_release_N": float(f_norm[last].mean()) if last.any() else nan,
            "force_estimate_rmse_N": rmse, "force_estimate_rmse_z_N": rmse_z, "insertion_resumes": resumes,
            "insertion_recoveries": sum(1 for e in trace if e["state"] in INSERT_BACK_OFF and e["t"] < t1)}


def _overshoot_mm(trace: list[dict[str, Any]], s: dict[str, np.ndarray], states: list[str]) -> float:
    """How far the commanded ``rel.z`` ran ahead of the robot's into the hole (mm), over the insertion
    and its stop: the command's wind-up into the bottom (a position-controlled robot presses with it)."""
    if not states:
        return float("nan")
    st = np.array(states)
    mask = np.isin(st, INSERT_MOVING + INSERT_STOP)
    if _entries(trace, SCREW):
        mask &= s["t"] < min(_entries(trace, SCREW))
    return float(s["z_lead_mm"][mask].max()) if mask.any() else float("nan")


def _residual_press_n(trace: list[dict[str, Any]], s: dict[str, np.ndarray]) -> float:
    """The press left after the insertion's stop (N): the mean true |F_z| over the last 0.1 s before
    the follower's gripper opens (the plunger held against the bottom by the stopped command)."""
    rel = _entries(trace, INSERT_RELEASE)
    if not rel or not s["t"].size:
        return float("nan")
    t = s["t"]
    win = (t >= rel[0] - 0.1) & (t < rel[0])
    return float(np.mean(np.abs(s["Fz_true_N"][win]))) if win.any() else float("nan")


#: free motion: from the observer's settling (3/K_R = 50 ms at 60 1/s, twice) to a margin before the first contact
FREE_FROM_S = 0.1
FREE_BEFORE_CONTACT_S = 0.02
#: the first contact: the true wrench's force leaves the held peg's weight (its start value) by this much
CONTACT_N = 0.2
#: a stop entered while the true contact force is below this (the program's f_down) is a false stop
FALSE_STOP_N = 0.5


def _free_motion_metrics(s: dict[str, np.ndarray], trace: list[dict[str, Any]]) -> dict[str, Any]:
    """The force estimate's error while the peg moves free, before its first contact (N): RMS of
    the 3-D error, its largest value and the mean per axis (the bias); and the false stops: entries
    into a stop state while the true contact force (beyond the held peg's weight) was below the
    program's release threshold 0.5 N (the estimate, not a contact, stopped the insertion)."""
    t = s["t"]
    if len(t) == 0:
        return {"free_motion_estimate_rmse_N": float("nan")}
    true = np.stack([s["Fx_true_N"], s["Fy_true_N"], s["Fz_true_N"]], axis=1)
    est = np.stack([s["Fx_est_N"], s["Fy_est_N"], s["Fz_est_N"]], axis=1)
    contact = np.linalg.norm(true - true[0], axis=1)
    false_stops = 0
    for e in trace:
        if e["state"] in INSERT_STOP:
            k = int(np.searchsorted(t, float(e["t"]) - 1e-9))
            if float(contact[max(0, k - 1):k + 1].max(initial=0.0)) < FALSE_STOP_N:
                false_stops += 1
    touching = contact > CONTACT_N
    t_contact = float(t[np.argmax(touching)]) if touching.any() else float(t[-1])
    free = (t >= FREE_FROM_S) & (t <= t_contact - FREE_BEFORE_CONTACT_S)
    if not free.any():
        return {"false_stops": false_stops, "free_motion_estimate_rmse_N": float("nan"), "first_contact_s": t_contact}
    err = est[free] - true[free]
    e = np.linalg.norm(err, axis=1)
    return {"false_stops": false_stops, "free_motion_estimate_rmse_N": float(np.sqrt(np.mean(e**2))),
            "free_motion_estimate_max_N": float(e.max()),
            "free_motion_estimate_bias_N": err.mean(axis=0).tolist(),
            "free_motion_s": float(free.sum() * (t[1] - t[0]) if len(t) > 1 else 0.0),
            "first_contact_s": t_contact}


def _cap_metrics(trace: list[dict[str, Any]], s: dict[str, np.ndarray], states: list[str], success: bool,
                 cell: Any, screw_min: float, screw_max: float) -> dict[str, Any]:
    screw = np.isin(np.array(states), SCREW) if states else np.zeros(0, dtype=bool)
    t_screw = _entries(trace, SCREW)
    stops = [t for t in _entries(trace, SCREW_STOP) if t_screw and t > t_screw[0]]
    # fastened: the torque guard ended the rotation, the program went on to the
    # release, *and* the scene agrees that the pins sit at the ends of the slots
    # (a rotation that jammed elsewhere also raises the torque)
    guard = bool(stops) and bool([t for t in _entries(trace, SCREW_RELEASE) if t > stops[0]])
    lock = _cap_lock(cell.world)
    fastened = guard and (lock is None or lock["cap_locked"])
    if screw.any():
        # the true contact force along the screwing axis: the force in the
        # bayonet's spring (the wrench at the TCP also carries the cap's weight)
        F = s["F_bayonet_N"][screw]
        fmin, fmax = float(F.min()), float(F.max())
        lost = bool(np.any(F <= 0.0))
        est = -s["Fz_est_N"][screw]  # rel.z presses the cap on (direction +1): F = -mu
        rmse = float(np.sqrt(np.mean((est - F) ** 2)))
        bias = float(np.mean(est - F))
        # the rotation starts at the switching force, which the paper sets at
        # F_max: the force is also reported after that entry transient
        ts = s["t"][screw]
        settled = ts >= ts[0] + ENTRY_S
        fmax_settled = float(F[settled].max()) if settled.any() else float("nan")
        fmin_settled = float(F[settled].min()) if settled.any() else float("nan")
        # the time spent above F_max (samples above × Ts); it was the span from the rotation's start to
        # the last sample above, which a single late excursion made seconds long
        entry_over = float(np.count_nonzero(F > screw_max) * cell.ts)
    else:
        fmin = fmax = float("nan")
        lost = False
        rmse = bias = fmax_settled = fmin_settled = float("nan")
        entry_over = 0.0
    tz = s["Tz_true_Nm"]
    peak_t = float(np.abs(tz[screw]).max()) if screw.any() else 0.0
    out = {"fastened": fastened, "contact_lost": lost, "force_min_N": fmin, "force_max_N": fmax,
           "peak_torque_Nm": peak_t, "screw_force_estimate_rmse_N": rmse, "screw_force_estimate_bias_N": bias,
           "force_min_settled_N": fmin_settled, "force_max_settled_N": fmax_settled,
           "time_above_f_max_s": entry_over,
           "force_margin_low_N": fmin - screw_min if screw.any() else float("nan"),
           "force_margin_high_N": screw_max - fmax if screw.any() else float("nan")}
    # the search for the slots' entries (psi misalignment): how long, and the force meanwhile (the
    # drop into the entries is a fall of 7.6 mm: no contact force can be kept over it)
    search = np.isin(np.array(states), SEARCH) if states else np.zeros(0, dtype=bool)
    out["psi_search_s"] = float(np.count_nonzero(search) * cell.ts)
    out["search_force_min_N"] = float(s["F_bayonet_N"][search].min()) if search.any() else float("nan")
    if lock is not None:
        out.update(lock)
    return out


#: how far past the slot's end a latched cap may read (deg): the pins' contact
#: compliance and the angle's measurement through the part poses
LOCK_PAST_STOP_DEG = 3.0


def _cap_lock(world: Any) -> dict[str, Any] | None:
    """Where the cap sits on the body, from the scene (None without a cap).

    Latched (``cap_locked``): the pins have left the vertical entries for the
    legs (``cap_turn_deg`` >= ``latch_angle_deg``, 11.8° by default) and are
    not past the slots' ends (<= ``stop_angle_deg`` + ``LOCK_PAST_STOP_DEG``),
    and the cap frame is within one leg height of the rim plane (the pins are
    in the legs, not under the skirt). ``cap_height_mm`` is the cap frame's
    height above its locked, unloaded position; ``cap_tilt_deg`` the angle
    between the cap's and the body's axes (reported, not judged: the skirt's
    play admits the paper's 5° misalignment, see PipetteGeometry).
    """
    angle = getattr(world, "cap_angle_deg", None)
    geometry = getattr(getattr(world, "scene", None), "geometry", None)
    if not callable(angle) or geometry is None or not hasattr(geometry, "latch_angle_deg"):
        return None
    turn = float(angle())
    rel = world.part_pose("body").inverse() * world.part_pose("cap")
    height = float(rel.translation[2] * 1000.0)
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(rel.rotation[2, 2])))))
    locked = (geometry.latch_angle_deg <= turn <= geometry.stop_angle_deg + LOCK_PAST_STOP_DEG
              and abs(height) <= geometry.leg_height)
    return {"cap_turn_deg": turn, "cap_height_mm": height, "cap_tilt_deg": tilt, "cap_locked": bool(locked)}


def _insertion_depth_mm(world: Any) -> tuple[float, float] | None:
    """How deep the plunger's tip sits in the body and how far off its axis (mm), from the scene."""
    try:
        offset = getattr(world, "part_offset", None)
        if offset is not None:  # the simulated world: straight from the scene's state
            d = offset("plunger", "body")
        else:
            b, pl = world.part_pose("body"), world.part_pose("plunger")
            d = b.rotation.T @ (pl.translation - b.translation)
    except (KeyError, AttributeError):
        return None
    return float(-d[2] * 1000.0), float(np.hypot(d[0], d[1]) * 1000.0)


def _bore_depth_mm(sim: Any) -> float | None:
    """The depth of the bore's bottom below its rim (mm), from the scene's geometry (None without one)."""
    depth = getattr(getattr(getattr(sim, "scene", None), "geometry", None), "bore_depth", None)
    return None if depth is None else float(depth)


#: peg-in-hole keys that load an arm from its file (robot=PATH)
ARM_KEYS = ("ee", "tool_axis", "tcp_offset_mm", "q_start", "servo_friction_ff", "observer_friction", "joints",
            "v_max", "a_max", "tau_max", "v_scale", "a_scale", "check")


def _make_cell(name: str, p: dict[str, Any]) -> Any:
    from forceskills.scenarios.cells import make_arm_cell, make_pipette_cell
    from forceskills.scenarios.driver_cells import make_egm_direct_cell, sim_keys

    runner_keys = ("program", "speed_mm_s", "switch_force_N", "robot", "max_time_s") + ARM_KEYS
    cell_keys = {k: v for k, v in sim_keys(p).items() if k not in runner_keys}
    arm = {k: p[k] for k in ARM_KEYS if str(p.get(k, "")) != ""}
    robot = str(p.get("robot", "yumi"))
    if robot == "egm-direct":
        if arm:
            raise ConfigError(f"{', '.join(arm)}: only with robot=PATH (an arm from its MJCF or URDF file)")
        return make_egm_direct_cell(name, p, cell_keys)
    if robot != "yumi":  # the Panda, or any arm from its MJCF/URDF file
        if cell_keys.pop("contact_model", FAST) != FAST:
            raise ConfigError("contact_model applies to the YuMi pipette cell (a peg cell has one model)")
        return make_arm_cell({**cell_keys, "robot": robot, **arm})
    if arm:
        raise ConfigError(f"{', '.join(arm)}: only with robot=PATH (an arm from its MJCF or URDF file)")
    return make_pipette_cell(PHASES[name], cell_keys, seed=int(p.get("seed", 0)))


def _video(sim: Any, options: RunOptions) -> tuple[Callable[[], str], bool]:
    """Start recording if asked; returns a finisher that writes the file and says what happened,
    and whether frames are being recorded."""
    if not options.video:
        return (lambda: ""), False
    try:
        sim.camera.start_recording(sim.time, fps=25.0)
    except Exception as exc:  # RenderingUnavailable and GL errors
        msg = f"video not written: rendering is not available here ({exc})"
        return (lambda: msg), False

    path = options.video

    def finish() -> str:
        frames = sim.camera.stop_recording()
        try:
            import imageio.v2 as imageio
        except ImportError:
            return "video not written: it needs imageio and imageio-ffmpeg (pip install 'forceskills[video]')"
        try:
            imageio.mimwrite(path, frames, fps=25, macro_block_size=8)
        except Exception as exc:  # noqa: BLE001 - report, do not crash the run
            return f"video not written: {exc}"
        return f"{path} ({len(frames)} frames at 25 fps)"

    return finish, True


def _snapshot(sim: Any, t: float, path: str) -> str:
    """One frame of the overview camera; says what happened (the run goes on either way)."""
    try:
        sim.camera.render(path)
    except Exception as exc:  # RenderingUnavailable and GL errors
        return f"snapshot at {t:g} s not written: {exc}"
    return f"snapshot at {sim.time:.2f} s: {path}"


def _cell_timing(sim: Any, run_s: float) -> dict[str, Any]:
    """Where the cell's wall time went (for ``forceskills bench``): MuJoCo's own
    step timer, the cell's read()/write() time and the program's run (its control
    loop, ``run_s``; the scene's set-up is outside it), all in s; and MuJoCo's
    timers of a step's stages, µs per step (``physics_us_per_step``)."""
    plant = sim.plant
    if not hasattr(plant, "physics_time"):
        return {}
    physics_s, steps = plant.physics_time()
    out: dict[str, Any] = {"physics_s": physics_s, "physics_steps": steps, "cell_s": float(sim.cell.wall_time),
                           "run_s": run_s}
    if steps:  # (the plant that keeps MuJoCo's step timer keeps its stages' too)
        out["physics_us_per_step"] = {k: 1e6 * v / steps for k, v in plant.physics_stages().items()}
    return out


def _viewer(sim: Any, options: RunOptions) -> tuple[Callable[[], None], Callable[[], None] | None]:
    """Open MuJoCo's passive viewer if asked: (close, sync) (sync is None without a viewer)."""
    if not options.viewer:
        return (lambda: None), None
    import os

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise ConfigError("--viewer needs a display (DISPLAY is not set); use --video FILE.mp4 instead")
    import mujoco.viewer

    handle = mujoco.viewer.launch_passive(sim.plant.model, sim.plant.data)
    return handle.close, handle.sync


def _plot_factory(name: str, p: dict[str, Any]) -> Callable[[str, dict[str, Any], ScenarioOutcome], None]:
    def plot(path: str, report: dict[str, Any], out: ScenarioOutcome) -> None:
        from forceskills.analysis.plots import plot_run

        s = out.series
        panels: list[list[str]] = []
        lines: list[tuple[str, float, str]] = []
        if name in ("peg-in-hole", "pipette"):  # Fig. 8: follower force and TCP velocity
            panels += [["Fx_est_N", "Fy_est_N", "Fz_est_N", "Fz_true_N"], ["vx_mm_s", "vy_mm_s", "vz_mm_s"]]
            lines += [("Fz_est_N", 1.0, "F_z up 1 N"), ("Fz_est_N", -1.0, ""), ("Fz_est_N", 0.5, "F_z down 0.5 N"),
                      ("Fz_est_N", -0.5, "")]
        if name in ("cap-rotation", "pipette"):  # Fig. 10: force along the screwing axis, torque
            s["Fc_est_N"] = -s["Fz_est_N"]
            panels += [["Fc_est_N", "F_bayonet_N"], ["Tz_est_Nm", "Tz_true_Nm"]]
            lines += [("Fc_est_N", 0.2, "F_min"), ("Fc_est_N", 0.5, "F_max"), ("Tz_est_Nm", 0.05, "|tau_z| 0.05 Nm"),
                      ("Tz_est_Nm", -0.05, "")]
        plot_run(path, report, s, lines, panels,
                 title=f"{name}: {'PASS' if report['success'] else 'FAIL'} (estimated and true wrench, state bands)")

    return plot


def _run(name: str, p: dict[str, Any], options: RunOptions,
         decorate: Callable[[Any], Callable[[], dict[str, Any]]] | None = None) -> ScenarioOutcome:
    """Run scenario ``name``'s program on its cell. ``decorate(sim)`` may wrap the cell's robot or
    wrench source before the run (fault injection); what it returns is called after the run and its
    dict goes into the metrics."""
    from forceskills.scenarios.driver_cells import LINKED_ROBOTS, run_on_driver
    from forceskills.skills.executor import run as run_program
    from forceskills.skills.language import load_program

    if p.get("robot") in LINKED_ROBOTS:  # a robot behind a driver: its own run and its own truth
        return run_on_driver(name, p, options)
    path = _program_path(name, p)
    program = load_program(path, _overrides(name, p))
    sim = _make_cell(name, p)
    decorated = decorate(sim) if decorate is not None else None
    cell = sim.cell
    finish_video, recording = _video(sim, options)
    close_viewer, sync_viewer = _viewer(sim, options)
    max_time = float(p.get("max_time_s") or MAX_TIME[name])
    rec = _Recorder(sim, capacity=min(int(max_time / cell.ts) + 1, 8192))
    every = max(1, int(round(0.25 / cell.ts)))
    t_wall = time.perf_counter()

    snapshots = sorted(options.snapshots)
    snapshot_msgs: list[str] = []

    def on_cycle(info: Any) -> None:
        rec(info)
        if recording:
            sim.camera.record(sim.time)
        if sync_viewer is not None and info.cycle % 10 == 0:
            sync_viewer()
        if options.progress is not None and info.cycle % every == 0:
            options.progress(info.t, max_time, info.state)
        while snapshots and info.t >= snapshots[0][0]:
            snapshot_msgs.append(_snapshot(sim, *snapshots.pop(0)))

    try:
        result = run_program(program, cell, max_time, on_cycle=on_cycle)
    finally:
        close_viewer()
    wall = time.perf_counter() - t_wall
    video_msg = finish_video()
    timing = _cell_timing(sim, wall)
    s = rec.series()
    trace = result.trace
    metrics: dict[str, Any] = {"program": str(path), "final_state": result.final_state}
    if name in ("peg-in-hole", "pipette"):
        metrics.update(_insertion_metrics(trace, s, rec.states, result.success, _bore_depth_mm(sim)))
        # physically inserted: the plunger's tip within 5 mm of the bore's bottom at the end
        where = _insertion_depth_mm(sim.world)
        if where is not None:
            depth, lateral = where
            metrics["insertion_depth_mm"] = depth
            metrics["insertion_lateral_mm"] = lateral
            bore = float(sim.scene.geometry.bore_depth)
            # in the bore: deep enough and on its axis (the clearance is 0.3 mm)
            metrics["inserted"] = bool(metrics["inserted"] and depth >= bore - 5.0 and lateral <= ON_AXIS_MM)
    if name in ("cap-rotation", "pipette"):
        metrics.update(_cap_metrics(trace, s, rec.states, result.success, sim, 0.2, 0.5))
    if name in ("peg-in-hole", "pipette"):
        metrics["overshoot_mm"] = _overshoot_mm(trace, s, rec.states)
        metrics["residual_press_N"] = _residual_press_n(trace, s)
    if name == "peg-in-hole" and "start_pose" in getattr(sim, "info", {}):  # an arm cell: its free motion
        metrics.update(_free_motion_metrics(s, trace))
    if name == "pipette":
        metrics["assembled"] = bool(result.success and metrics.get("inserted") and metrics.get("fastened"))
    metrics["real_time_factor"] = float(cell.time / wall) if wall > 0 else math.inf
    metrics["qp_failure_reasons"] = dict(result.failure_reasons)
    if decorated is not None:
        metrics.update(decorated())
    look = sim.look_and_move
    safety = dict(cell.safety_report())
    safety.update({"final_state": result.final_state, "held_cycles_executor": result.held_cycles})
    extra: dict[str, Any] = {"_plot": _plot_factory(name, p), "look_and_move": look, "safety": safety}
    if video_msg:
        extra["video"] = video_msg
    if snapshot_msgs:
        extra["snapshots"] = snapshot_msgs
    if timing:
        extra["cell_timing"] = timing
    if "start_pose" in getattr(sim, "info", {}):  # an arm cell: the pose, gains and friction it chose
        extra["arm_cell"] = {k: v for k, v in sim.info.items() if k not in ("params", "physics")}
    # the task succeeded when the program reached its success state *and* the
    # scene agrees: the plunger is in, the cap fastened (a release after a false
    # positive would otherwise count)
    success = bool(result.success)
    if name == "peg-in-hole":
        success = success and bool(metrics.get("inserted"))
    elif name == "cap-rotation":
        success = success and bool(metrics.get("fastened"))
    else:
        success = success and bool(metrics.get("assembled"))
    sim.close()
    return ScenarioOutcome(success, metrics, trace, result.cycle_times_s, result.failures, cell.time,
                           extra=extra, series=s, failure_reasons=dict(result.failure_reasons),
                           infeasible_groups=dict(result.infeasible_groups),
                           scaled_cycles=result.scaled_cycles,
                           kernels_compiled_in_loop=result.kernels_compiled_in_loop)


_COMMON = (
    Param("x_offset_mm", 0.0, "mm", "offset of the approach pose along x", float, -20.0, 20.0),
    Param("y_offset_mm", 0.0, "mm", "offset of the approach pose along y", float, -20.0, 20.0),
    Param("phi_offset_deg", 0.0, "deg", "offset of the approach pose about x (phi)", float, -20.0, 20.0),
    Param("theta_offset_deg", 0.0, "deg", "offset of the approach pose about y (theta)", float, -20.0, 20.0),
    Param("psi_offset_deg", 0.0, "deg", "bayonet misalignment of the cap (psi)", float, -180.0, 180.0),
    Param("clearance_mm", 0.3, "mm", "diametral clearance plunger/bore", float, 0.05, 2.0),
    Param("stiffness_N_m", 1450.0, "N/m", "contact stiffness along the screwing axis", float, 100.0, 20000.0),
    Param("speed_mm_s", 75.0, "mm/s", "insertion speed (the program's ins.speed)", float, 1.0, 200.0),
    Param("torque_noise_Nm", 0.01, "Nm", "std of the motor-torque measurement noise", float, 0.0, 1.0),
    Param("rate_hz", 250.0, "Hz", "controller rate (250, 500 or 1000)", float, 250.0, 1000.0),
    Param("seed", 0, "", "noise seed", int, 0, 2**31),
    Param("program", "", "", "a .task file to run instead of the shipped program", str),
    Param("max_time_s", 0.0, "s", "limit of simulated time (0: the scenario's default)", float, 0.0, 3600.0),
    Param("wrench", "sensorless", "", "the wrench source: the momentum observer on the measured torques, or "
          "none (a program with force guards or F/A axes is then refused before motion); robot=franka|franky-sim: "
          "also robot_estimate (Franka's own)", str, choices=("sensorless", "none", "robot_estimate")),
    Param("contact_model", FAST, "", "the parts' collision geometry: fast (the surfaces split by what touches "
          "them, filtered) or detailed (every part geom against every other; docs/simulation.md)", str,
          choices=CONTACT_MODELS),
)
#: the YuMi through EGM (the fake, a real one, the reference run without the network): docs/egm.md
_EGM = ("egm", "egm-fake", "egm-direct")

#: loading an arm from its file (robot=PATH): the loader's keys (docs/robots.md) and the cell's
_ARM = (
    Param("ee", "", "", "robot=PATH: the arm's end-effector frame (body, link or site); the peg hangs from it", str),
    Param("tool_axis", "", "", "robot=PATH: the ee frame's axis the peg hangs along (+x..-z; default: the one "
          "along the last joint's axis)", str, choices=("", "+x", "-x", "+y", "-y", "+z", "-z")),
    Param("tcp_offset_mm", "", "mm", "robot=PATH: the grasp point's distance from ee along the tool axis (default "
          "0: at ee)", str),
    Param("q_start", "", "rad", "robot=PATH: the start configuration, comma-separated (default: searched from the "
          "arm's kinematics)", str),
    Param("servo_friction_ff", "", "", "robot=PATH: the file's joint friction the servo feeds forward: none, viscous "
          "(default) or full", str, choices=("", "none", "viscous", "full")),
    Param("observer_friction", "", "", "robot=PATH: the observer's friction model (viscous, coulomb, bounded, "
          "coulomb_bounded)", str),
    Param("joints", "", "", "robot=PATH: the controlled joints, comma-separated (default: the chain to ee)", str),
    Param("v_max", "", "rad/s", "robot=PATH: joint speed limits: one value, one per joint or NAME:VALUE pairs", str),
    Param("a_max", "", "rad/s2", "robot=PATH: joint acceleration limits, as v_max", str),
    Param("tau_max", "", "Nm", "robot=PATH: joint effort limits, as v_max", str),
    Param("v_scale", "", "", "robot=PATH: scale of the speed limits, in (0, 1]", str),
    Param("a_scale", "", "", "robot=PATH: scale of the acceleration limits, in (0, 1]", str),
    Param("check", "", "", "robot=PATH: compare the frames with MuJoCo's at load (true/false)", str),
)

register(Scenario(
    "peg-in-hole",
    "phase 1 (section 6): the YuMi inserts the plunger into the pipette body (examples/plunger_insertion.task)",
    _COMMON + (Param("robot", "yumi", "", "the robot: yumi, panda, an MJCF/URDF file of a 6- or 7-joint arm "
                     "(with ee=FRAME), or one behind a driver (franka, franky-sim: docs/franka.md; egm-fake, egm, "
                     "egm-direct: docs/egm.md)", str),) + _ARM + driver_params("peg-in-hole"),
    lambda p, o: _run("peg-in-hole", p, o),
    renders=True,
    check=_check_program("peg-in-hole"),
))
#: the paper switches to the rotation at F_z^thr,up = F_max = 0.5 N: on the
#: boundary of the invariant set, so the estimate's lag puts the true force
#: above F_max at the switch; the shipped programs switch at 0.4 N, and 0.5
#: reproduces the paper (docs/simulation.md, "The entry transient")
_CAP = (Param("switch_force_N", 0.4, "N", "F_z^thr,up: |Fz| that ends the approach and starts the rotation (the "
              "program's cap.f_switch; the paper: 0.5)", float, 0.05, 5.0),)

register(Scenario(
    "cap-rotation",
    "phase 2 (section 7): force-constrained rotation of the bayonet cap (examples/cap_rotation.task)",
    _COMMON + _CAP + (Param("robot", "yumi", "", "the robot (egm*: docs/egm.md)", str, choices=("yumi", *_EGM)),)
    + driver_params("cap-rotation"),
    lambda p, o: _run("cap-rotation", p, o),
    renders=True,
    check=_check_program("cap-rotation"),
))
register(Scenario(
    "pipette",
    "section 8: insertion, cap grasp, look-and-move alignment, cap rotation (examples/pipette.task)",
    _COMMON + _CAP + (Param("robot", "yumi", "", "the robot (egm*: docs/egm.md)", str, choices=("yumi", *_EGM)),)
    + driver_params("pipette"),
    lambda p, o: _run("pipette", p, o),
    renders=True,
    check=_check_program("pipette"),
))
