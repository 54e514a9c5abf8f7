"""The shipped programs built with the Python API: twins of ``examples/*.task`` (sections 6.2, 7.2, 8).

Each function returns the :class:`~forceskills.skills.program.Program` that the
corresponding ``.task`` file parses to; ``tests/skills/test_language_equivalence.py``
asserts the equality. Values go through :func:`~forceskills.skills.units.si`,
the conversion the parser uses, so the floats are identical.

Paper parameters: insertion (6.3) ż_trg = 75 mm/s, M_rot = 0.1 kg·m²/rad,
D_rot = 15 N·m·s/rad, F_z^up = 1 N, F_z^down = 0.5 N; cap (7.3) ż_trg = 1 mm/s,
M = 0.5 kg, M_rot = 0.2 kg·m²/rad, D = 40 N·s/m, D_rot = 50 N·m·s/rad,
F ∈ [0.2, 0.5] N, K ∈ [1300, 1600] N/m, ψ̇_trg = 0.1 rad/s, |τ_z^thr| = 0.05 N·m.
Departures (docs/simulation.md): the insertion's lateral admittance M = 0.5 kg,
D = 150 N·s/m (the paper's 0.2 kg, 15 N·s/m are unstable at the bore's entry), its
depth-aware stop, slow last millimetres, force-bounded press and one retry; the cap's
switch at 0.4 N (the paper: 0.5 N = F_max).
"""

from __future__ import annotations

from dataclasses import dataclass

from forceskills.skills.guards import Fx, Fy, Fz, Tz, pos, time_in_state, vel
from forceskills.skills.program import Failure, If, Pose, Program, State, Success, Timeout, Until
from forceskills.skills.units import si
from forceskills.skills.vocabulary import (
    CloseGripper,
    Compliant,
    ForceBounded,
    MoveAlong,
    MoveTo,
    OpenGripper,
    RotateAbout,
    Skill,
    Stop,
)


@dataclass(frozen=True)
class InsertionParams:
    """``params ins`` of plunger_insertion.task (section 6.3, and the departures it documents)."""

    v_approach: float = si(50, "mm/s")
    speed: float = si(75, "mm/s")
    v_seat: float = si(10, "mm/s")
    v_retry: float = si(20, "mm/s")
    z_seat: float = si(-16, "mm")
    z_bottom: float = si(-11, "mm")
    M: float = si(0.5, "kg")
    M_rot: float = si(0.1, "kgm2/rad")
    D: float = si(150, "Ns/m")
    D_rot: float = si(15, "Nms/rad")
    f_up: float = si(1, "N")
    f_down: float = si(0.5, "N")
    settle: float = si(0.2, "s")
    a_stop: float = si(5, "m/s2")
    t_back: float = si(0.2, "s")
    F_min: float = si(1, "N")
    F_max: float = si(3, "N")
    K_min: float = si(15000, "N/m")
    K_max: float = si(35000, "N/m")
    F_noise: float = si(0.25, "N")
    gamma: float = si(1, "m/s2")
    f_retry: float = si(5, "N")
    v_stuck: float = si(0.5, "mm/s")
    t_stuck: float = si(1, "s")


@dataclass(frozen=True)
class CapParams:
    """``params cap`` of cap_rotation.task (section 7.3)."""

    v_approach: float = si(50, "mm/s")
    speed: float = si(1, "mm/s")
    M: float = si(0.5, "kg")
    M_rot: float = si(0.2, "kgm2/rad")
    D: float = si(40, "Ns/m")
    D_rot: float = si(50, "Nms/rad")
    f_switch: float = si(0.4, "N")
    F_min: float = si(0.2, "N")
    F_max: float = si(0.5, "N")
    K_min: float = si(1300, "N/m")
    K_max: float = si(1600, "N/m")
    F_noise: float = si(0.075, "N")
    screw_speed: float = si(0.1, "rad/s")
    tau_thr: float = si(0.05, "Nm")
    z_engaged: float = si(-33, "mm")
    t_search: float = si(6, "s")
    f_engaged: float = si(0.25, "N")


INS = InsertionParams()
CAP = CapParams()

APPR_INS = Pose("appr_ins", (("x", si(0, "mm")), ("y", si(0, "mm")), ("z", si(-30, "mm")), ("phi", si(0, "deg")),
                             ("theta", si(0, "deg"))), from_cell=True)
CAP_ALIGNED = Pose("cap_aligned", (("x", si(0, "mm")), ("y", si(0, "mm")), ("z", si(-5, "mm")), ("phi", si(0, "deg")),
                                   ("theta", si(0, "deg")), ("psi", si(0, "deg"))), from_cell=True)


# ------------------------------------------------------------- insertion
def ins_compliance(p: InsertionParams = INS) -> Skill:
    """A on (x, y, phi, theta) with the insertion's admittance (6.2 step 2)."""
    return Compliant(("x", "y", "phi", "theta"), mass=p.M, damping=p.D, mass_rot=p.M_rot, damping_rot=p.D_rot)


def compliant_insertion(p: InsertionParams = INS) -> Skill:
    """z V at 75 mm/s, (x, y, phi, theta) A: the paper's ``MoveAlongZ [..]-Admittance[..]``."""
    return MoveAlong("z", p.speed) + ins_compliance(p)


def ins_stop(p: InsertionParams = INS) -> Skill:
    """Stopping motion: z decelerates to 0 within a_stop (not reached under the default jerk limit:
    docs/simulation.md), (x, y, phi, theta) stay compliant."""
    return Stop(("z",), a_max=p.a_stop) + ins_compliance(p)


def ins_seat(p: InsertionParams = INS) -> Skill:
    """The last millimetres: z V at v_seat, compliant."""
    return MoveAlong("z", p.v_seat) + ins_compliance(p)


def ins_press(p: InsertionParams = INS) -> Skill:
    """The press on the bottom: z force-bounded in [F_min, F_max] (29) at zero velocity, compliant."""
    return ForceBounded("z", p.F_min, p.F_max, p.K_min, p.K_max, direction=+1, noise=p.F_noise,
                        gamma=p.gamma) + ins_compliance(p)


def ins_retry(p: InsertionParams = INS) -> Skill:
    """The retry: z V at v_retry under the bound [0, f_retry], compliant."""
    return ForceBounded("z", 0.0, p.f_retry, p.K_min, p.K_max, direction=+1, speed=p.v_retry, noise=p.F_noise,
                        gamma=p.gamma) + ins_compliance(p)


#: the insertion's state names in plunger_insertion.task (pipette.task renames some)
INSERTION_NAMES = {"approach": "approach", "insert": "insert", "contact": "contact", "seat": "seat",
                   "stopping": "stopping", "back_off": "back_off", "retry": "retry", "release": "release"}


def insertion_states(p: InsertionParams = INS, names: dict[str, str] | None = None) -> list[State]:
    """Fig. 6(a) with a depth-aware stop, slow last millimetres, a force-bounded press and one retry."""
    n = {**INSERTION_NAMES, **(names or {})}
    z = pos("z")
    bottom = z >= p.z_bottom
    return [
        State(n["approach"], MoveTo("appr_ins", v_max=p.v_approach), (Timeout(10, "failed"),)),
        State(n["insert"], compliant_insertion(p), (Until(z >= p.z_seat, n["seat"]),
                                                   If(abs(Fz) >= p.f_up, n["contact"]), Timeout(5, "failed"))),
        State(n["contact"], ins_stop(p), (If(abs(Fz) < p.f_down, n["insert"]),
                                          Until(time_in_state >= p.settle, n["back_off"]))),
        State(n["seat"], ins_seat(p), (Until(abs(Fz) >= p.f_up, n["stopping"]), Timeout(10, "failed"))),
        State(n["stopping"], ins_press(p), (If(abs(Fz) < p.f_down, n["seat"]),
                                            Until((time_in_state >= p.settle) & bottom, n["release"]),
                                            Until(time_in_state >= p.settle, n["back_off"]))),
        State(n["back_off"], MoveAlong("z", -p.v_retry) + ins_compliance(p), (Until(time_in_state >= p.t_back),)),
        State(n["retry"], ins_retry(p), (Until(bottom & (abs(Fz) >= p.f_up), n["release"], dwell=p.settle),
                                         If((abs(Fz) >= p.f_up) & (abs(vel("z")) <= p.v_stuck), "failed",
                                            dwell=p.t_stuck),
                                         Timeout(10, "failed"))),
        State(n["release"], OpenGripper("follower"), (Timeout(3, "failed"),)),
    ]


def plunger_insertion() -> Program:
    """examples/plunger_insertion.task (section 6.2)."""
    return Program("plunger_insertion", (*insertion_states(), Success("done"), Failure("failed")),
                   (APPR_INS,), task="rel")


# ----------------------------------------------------------------- cap
def cap_compliance(p: CapParams = CAP) -> Skill:
    return Compliant(("x", "y", "phi", "theta"), mass=p.M, damping=p.D, mass_rot=p.M_rot, damping_rot=p.D_rot)


def cap_force_bound(p: CapParams = CAP) -> Skill:
    """z force-bounded in [0.2, 0.5] N for K in [1300, 1600] N/m, pressing along +z (7.2 step 3)."""
    return ForceBounded("z", p.F_min, p.F_max, p.K_min, p.K_max, direction=+1, noise=p.F_noise)


def cap_approach(p: CapParams = CAP) -> Skill:
    """z V at 1 mm/s, (x, y, phi, theta, psi) A (7.2 step 2)."""
    return MoveAlong("z", p.speed) + Compliant(("x", "y", "phi", "theta", "psi"), mass=p.M, damping=p.D,
                                               mass_rot=p.M_rot, damping_rot=p.D_rot)


def cap_screw(p: CapParams = CAP) -> Skill:
    """z F, psi V at 0.1 rad/s, (x, y, phi, theta) A (7.2 step 3)."""
    return cap_force_bound(p) + RotateAbout("psi", p.screw_speed) + cap_compliance(p)


def cap_stop(p: CapParams = CAP) -> Skill:
    """psi decelerates to 0 with the force bound and the compliance kept (7.2 step 4)."""
    return cap_force_bound(p) + Stop(("psi",)) + cap_compliance(p)


def cap_phase_states(p: CapParams = CAP, names: tuple[str, str, str, str] = (
        "contact", "screw", "stopping", "release")) -> list[State]:
    """The cap states after the approach (Fig. 6(b) steps 2-5), with the search for the slots' entries
    when the bayonet is misaligned in psi (the skirt sits on the pins, short of z_engaged)."""
    contact, screw, stop, rel = names
    z = pos("z")
    return [
        State(contact, cap_approach(p), (Until((abs(Fz) >= p.f_switch) & (z >= p.z_engaged), screw),
                                         If(abs(Fz) >= p.f_switch, "search_back"), Timeout(60, "failed"))),
        State("search_back", cap_force_bound(p) + RotateAbout("psi", -p.screw_speed) + cap_compliance(p),
              (Until(z >= p.z_engaged, "engage"), Timeout(p.t_search, "search_forward"))),
        State("search_forward", cap_force_bound(p) + RotateAbout("psi", p.screw_speed) + cap_compliance(p),
              (Until(z >= p.z_engaged, "engage"), Timeout(40, "failed"))),
        State("engage", cap_stop(p), (Until(abs(Fz) >= p.f_engaged, screw, dwell=0.05), Timeout(5, "failed"))),
        # the slot's end resists the screwing (+psi): T_z <= -tau_thr; a torque of the other sign is the
        # search's push against an entry's wall, which the screw turns away from
        State(screw, cap_screw(p), (Until(Tz <= -p.tau_thr), Timeout(60, "failed"))),
        State(stop, cap_stop(p), (Timeout(2, "failed"),)),
        State(rel, OpenGripper("leader"), (Timeout(3, "failed"),)),
    ]


def cap_rotation() -> Program:
    """examples/cap_rotation.task (section 7.2)."""
    states = [State("approach", MoveTo("cap_aligned", v_max=CAP.v_approach), (Timeout(10, "failed"),)),
              *cap_phase_states()]
    return Program("cap_rotation", (*states, Success("done"), Failure("failed")), (CAP_ALIGNED,), task="rel")


# -------------------------------------------------------------- pipette
RETREAT_SPEED = si(20, "mm/s")
RETREAT_TIME = si(1, "s")
V_TRANSFER = si(100, "mm/s")
V_SLOW = si(20, "mm/s")


def pipette() -> Program:
    """examples/pipette.task (section 8): insertion, release, retreat, cap grasp (pre-grasp, grasp,
    lift), look-and-move alignment, rotation."""
    states = [
        *insertion_states(names={"approach": "approach_insertion", "contact": "ins_contact",
                                 "stopping": "stop_insertion", "release": "release_plunger"}),
        State("retreat", MoveAlong("z", -RETREAT_SPEED), (Until(time_in_state >= RETREAT_TIME),)),
        State("to_cap", MoveTo("cap_pregrasp", v_max=V_TRANSFER), (Timeout(20, "failed"),)),
        State("reach_cap", MoveTo("cap_grasp", v_max=V_SLOW), (Timeout(10, "failed"),)),
        State("grasp_cap", CloseGripper("follower"), (Timeout(3, "failed"),)),
        State("lift_cap", MoveTo("cap_lift", v_max=V_SLOW), (Timeout(10, "failed"),)),
        State("over_body", MoveTo("cap_approach", v_max=V_TRANSFER), (Timeout(20, "failed"),)),
        State("align_cap", MoveTo("cap_aligned", v_max=V_SLOW), (Timeout(10, "failed"),)),
        *cap_phase_states(names=("cap_contact", "screw", "stop_rotation", "release_cap")),
        Success("done"),
        Failure("failed"),
    ]
    poses = (APPR_INS, CAP_ALIGNED, *(Pose(n, from_cell=True) for n in ("cap_pregrasp", "cap_grasp", "cap_lift",
                                                                         "cap_approach")))
    return Program("pipette", tuple(states), poses, task="rel")


# -------------------------------------------------------------- baseline
@dataclass(frozen=True)
class BaselineParams:
    """``params base`` of baseline_insertion.task (the what-if program of 4.4)."""

    v_approach: float = si(50, "mm/s")
    speed: float = si(10, "mm/s")
    side_speed: float = si(1, "mm/s")
    f_side_on: float = si(2, "N")
    f_side_off: float = si(0.5, "N")
    f_done: float = si(10, "N")


BASE = BaselineParams()


def baseline_insertion(p: BaselineParams = BASE) -> Program:
    """examples/baseline_insertion.task: stiff position control, guarded moves (section 4.4)."""
    fail = Timeout(5, "failed")
    states = [
        State("approach", MoveTo("appr_ins", v_max=p.v_approach), (Timeout(10, "failed"),)),
        State("insert", MoveAlong("z", p.speed), (
            If(Fx <= -p.f_side_on, "away_minus_x"), If(Fx >= p.f_side_on, "away_plus_x"),
            If(Fy <= -p.f_side_on, "away_minus_y"), If(Fy >= p.f_side_on, "away_plus_y"),
            Until(abs(Fz) >= p.f_done), Timeout(15, "failed"))),
        State("stop", Stop(("z",)), (Until(time_in_state >= si(0.2, "s")),)),
        State("release", OpenGripper("follower"), (Timeout(3, "failed"),)),
        Success("done"),
        State("away_minus_x", MoveAlong("x", -p.side_speed), (If(Fx >= -p.f_side_off, "insert"), fail)),
        State("away_plus_x", MoveAlong("x", p.side_speed), (If(Fx <= p.f_side_off, "insert"), fail)),
        State("away_minus_y", MoveAlong("y", -p.side_speed), (If(Fy >= -p.f_side_off, "insert"), fail)),
        State("away_plus_y", MoveAlong("y", p.side_speed), (If(Fy <= p.f_side_off, "insert"), fail)),
        Failure("failed"),
    ]
    return Program("baseline_insertion", tuple(states), (APPR_INS,), task="rel")


#: example file name -> Python-API builder
SHIPPED = {
    "plunger_insertion.task": plunger_insertion,
    "cap_rotation.task": cap_rotation,
    "pipette.task": pipette,
    "baseline_insertion.task": baseline_insertion,
}

__all__ = [
    "BASE", "CAP", "BaselineParams", "CapParams", "INS", "InsertionParams", "SHIPPED", "baseline_insertion",
    "cap_rotation", "pipette", "plunger_insertion",
]
