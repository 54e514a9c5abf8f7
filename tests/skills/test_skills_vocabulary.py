"""The Python API of skills, guards and programs (section 4.3 Remark 5; Fig. 6).

Validation of the vocabulary (ranges, axis kinds, compositions), guard
construction, description and compiled evaluation (cheap, NaN-safe), and the
structural checks of programs built in Python.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceskills.errors import ConfigError
from forceskills.skills import (
    AllOf,
    AnyOf,
    CloseGripper,
    Compliant,
    F,
    F_norm,
    Failure,
    ForceBounded,
    Fx,
    Fz,
    If,
    Motion,
    MoveAlong,
    MoveTo,
    OpenGripper,
    Pose,
    Program,
    ProgramError,
    RotateAbout,
    Signal,
    State,
    Stop,
    Success,
    T,
    T_norm,
    Timeout,
    Tz,
    Until,
    Wait,
    pos,
    si,
    time_in_state,
    vel,
)
from forceskills.skills.guards import GuardInputs, compile_condition
from forceskills.skills.units import UNITS, describe_dimension


def test_units() -> None:
    assert si(75, "mm/s") == 0.075
    assert si(90, "deg") == 90 * (math.pi / 180)
    assert si(1.3, "N/mm") == 1300.0
    assert si(1, "kg·m²/rad") == si(1, "kgm2/rad") == 1.0
    assert UNITS["N·s/m"].dimension == "damping" and UNITS["Nms/rad"].dimension == "rotational damping"
    assert describe_dimension("speed") == "a speed (mm/s, m/s)"
    with pytest.raises(ConfigError, match="unknown unit"):
        si(1, "furlong")


def test_skills_validate_their_parameters() -> None:
    with pytest.raises(ConfigError, match="RotateAbout"):
        MoveAlong("psi", 0.1)
    with pytest.raises(ConfigError, match="MoveAlong"):
        RotateAbout("z", 0.1)
    with pytest.raises(ConfigError, match="must not be zero"):
        MoveAlong("z", 0.0)
    with pytest.raises(ConfigError, match="speed 0.1 exceeds v_max 0.05"):
        MoveAlong("z", 0.1, v_max=0.05)
    # the same for a force-bounded speed (it was capped at v_max without a word; issue 15's stop 30)
    with pytest.raises(ConfigError, match="ForceBounded speed 0.1 exceeds v_max 0.05"):
        ForceBounded("z", 0.2, 5.0, 1e4, 2e4, speed=-0.1, v_max=0.05)
    with pytest.raises(ConfigError, match="unknown axis"):
        Compliant("x w", mass=1, damping=1)
    with pytest.raises(ConfigError, match="on angular axes needs M_rot"):
        Compliant("x psi", mass=1, damping=1)
    with pytest.raises(ConfigError, match="M_rot applies to angular axes"):
        Compliant("x", mass=1, damping=1, mass_rot=1, damping_rot=1)
    with pytest.raises(ConfigError, match="positive"):
        Compliant("x", mass=-1, damping=1)
    with pytest.raises(ConfigError, match="M needs D too"):
        MoveAlong("z", 0.1, mass=1)
    with pytest.raises(ConfigError, match="needs F_min < F_max"):
        ForceBounded("z", 0.5, 0.2, 1300, 1600)
    with pytest.raises(ConfigError, match="needs K_min <= K_max"):
        ForceBounded("z", 0.2, 0.5, 1600, 1300)
    with pytest.raises(ConfigError, match="direction"):
        ForceBounded("z", 0.2, 0.5, 1300, 1600, direction=2)
    with pytest.raises(ConfigError, match="v_max_rot applies to angular axes"):
        Stop(("z",), v_max_rot=1.0)
    with pytest.raises(ConfigError, match="positive"):
        Wait(0)
    with pytest.raises(ConfigError, match="gripper names"):
        OpenGripper("left hand")
    with pytest.raises(ConfigError, match="commanded by both"):
        MoveAlong("z", 0.1) + Compliant("z x", mass=1, damping=1)
    with pytest.raises(ConfigError, match="only one Stop without axes"):
        Stop() + Stop()


def test_composition_flattens_and_sorts() -> None:
    a, b, c = MoveAlong("z", 0.01), Compliant(["y", "x"], mass=1, damping=2), Stop(("psi",))
    assert (a + b) + c == a + (b + c) == Motion((a, b, c))
    assert b.axes == ("x", "y")  # task-vector order
    assert (a + b + c).axes_named == ("z", "x", "y", "psi")
    assert not (a + b).completes and (a + b + c).completes
    assert (a + b).label == "z:V - x:VA y:VA"
    assert MoveAlong("rel.z", 0.1).axes_named == ("rel.z",)


def test_limits_and_commands() -> None:
    mv = MoveAlong("z", 0.5)  # above the default v_max 0.25: the limit follows the speed
    lim = mv.limits_for(False, 0.5)
    assert lim is not None and lim.v_max == 0.5
    assert MoveAlong("z", 0.1).limits_for(False, 0.1) is None
    assert Stop(a_max=2.0).limits_for(False).a_max == 2.0  # type: ignore[union-attr]
    fb = ForceBounded("z", 0.2, 0.5, 1300, 1600, gamma=0.1, noise=0.01)
    bound = fb.force_bound()
    assert (bound.f_min, bound.f_max, bound.k_min, bound.k_max, bound.gamma, bound.noise) == (
        0.2, 0.5, 1300, 1600, 0.1, 0.01)


def test_guard_construction_and_description() -> None:
    g = (abs(Fz) >= 1.0) & (T_norm < 0.1) | (time_in_state > 2.0)
    assert isinstance(g, AnyOf) and isinstance(g.terms[0], AllOf)
    assert g.describe() == "(|Fz| >= 1 N and |T| < 0.1 Nm) or time > 2 s"
    assert (vel("psi") < 0.1).describe() == "dot(psi) < 0.1 rad/s"
    assert (pos("rel.z") > 0.01).describe() == "rel.z > 0.01 m"
    assert (F("arm.z") > 1).describe() == "F(arm.z) > 1 N" and (T("psi") > 1).describe() == "Tz > 1 Nm"
    assert abs(F_norm) == F_norm
    assert Tz.dimension == "torque" and vel("x").dimension == "speed" and pos("phi").dimension == "angle"
    with pytest.raises(ConfigError):
        F("psi")
    with pytest.raises(ConfigError):
        T("z")
    with pytest.raises(ConfigError):
        Signal("wrench", "w")
    with pytest.raises(ConfigError):
        Fz >= math.inf  # noqa: B015


def test_compiled_guards_are_cheap_comparisons() -> None:
    names = ["rel.x", "rel.y", "rel.z", "rel.phi", "rel.theta", "rel.psi"]

    def resolve(a: str) -> int:
        return names.index(a if "." in a else f"rel.{a}")

    mu = np.array([3.0, 4.0, -1.2, 0.0, 0.0, 0.06])
    x = np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.3])
    xd = np.array([0.0, 0.0, 0.075, 0.0, 0.0, -0.1])
    s = GuardInputs(mu, x, xd)
    s.t = 0.3
    lin, ang = (0, 1, 2), (3, 4, 5)

    def ev(c: object) -> bool:
        return compile_condition(c, resolve, lin, ang)(s)  # type: ignore[arg-type]

    assert ev(abs(Fz) >= 1.0) and not ev(Fz >= 1.0) and ev(Fz <= -1.0)
    assert ev(abs(Tz) >= 0.05) and ev(F_norm > 5.0) and not ev(F_norm > 5.2)
    assert ev(pos("z") >= 0.02) and ev(vel("z") > 0.07) and ev(abs(vel("psi")) >= 0.1)
    assert ev(time_in_state >= 0.3) and not ev(time_in_state > 0.3)
    assert ev((Fx > 10) | (Fz < -1)) and not ev((Fx > 10) & (Fz < -1))
    mu[2] = np.nan  # an unknown wrench never fires a guard
    assert not ev(abs(Fz) >= 1.0) and not ev(abs(Fz) < 1.0)
    with pytest.raises(ValueError):
        compile_condition(F("arm.z") > 1, resolve)


def test_program_structure_is_validated() -> None:
    ok = Program("p", (State("a", MoveAlong("z", 0.1), (Until(abs(Fz) >= 1),)), Success("done")))
    assert ok.initial.name == "a" and ok.next_state("a") == ok.state("done")
    cases = [
        ((State("a", Wait(1)), State("a", Wait(1)), Success("done")), "duplicate state name 'a'"),
        ((State("a", MoveAlong("z", 0.1), (If(abs(Fz) > 1, "nowhere"),)), Success("d")),
         "transition to undefined state 'nowhere'"),
        ((State("a", Wait(1), (Until(abs(Fz) > 1, "done"),)), State("b", Wait(1)), Success("done")),
         "state 'b' is unreachable"),
        ((State("a", MoveAlong("z", 0.1)), Success("done")), "state 'a' never ends"),
        ((State("a", Wait(1), (Timeout(2, "d"),)), Success("d"), State("b", Wait(1))),
         "state 'b' continues to the next state, but it is the last one"),
        ((Success("d"), State("a", Wait(1))), "the first state 'd' is terminal"),
        ((State("a", Wait(1), (Timeout(1, "f"),)), Failure("f")), "no success state"),
        ((), "no states"),
        ((State("a", MoveTo("nowhere")), Success("d")), "MoveTo an undefined pose 'nowhere'"),
    ]
    for states, msg in cases:
        with pytest.raises(ProgramError) as ei:
            Program("p", states)
        assert any(msg in str(d) for d in ei.value.errors), (msg, [str(d) for d in ei.value.errors])
    with pytest.raises(ConfigError, match="needs a target"):
        Until(abs(Fz) > 1).__class__("if", abs(Fz) > 1)
    with pytest.raises(ConfigError, match="timeout must be positive"):
        Timeout(0, "f")
    with pytest.raises(ConfigError, match="terminal state"):
        State("d", Wait(1), kind="success")


def test_poses() -> None:
    p = Pose("p", {"z": 0.1, "x": 0.0})
    assert p.values == (("x", 0.0), ("z", 0.1)) and p.as_dict() == {"x": 0.0, "z": 0.1}
    assert Pose("c", from_cell=True).values is None
    with pytest.raises(ConfigError, match="needs values"):
        Pose("p")
    with pytest.raises(ConfigError, match="unknown axis"):
        Pose("p", {"w": 1.0})


def test_until_overrides_completion() -> None:
    s = State("stop", Stop(), (If(abs(Fz) < 0.5, "stop"), Until(time_in_state >= 0.2)))
    assert s.has_until and s.sequential
    s2 = State("g", CloseGripper("left"), (Timeout(2, "f"),))
    assert s2.sequential and not s2.has_until
