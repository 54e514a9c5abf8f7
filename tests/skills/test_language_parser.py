"""The task language: every construct parses to the expected Program, every checker
error is reported at its place (section 4.4; issue 4, "The task-level language").

Error cases mark the expected location with ``⟪`` just before the offending
token (helpers in ``language_helpers.py``).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from language_helpers import assert_error_at, diagnostics, located, prog

from forceskills.cli import main
from forceskills.control.commands import Mode
from forceskills.skills import (
    CloseGripper,
    Compare,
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
    load_program,
    parse_program,
    pos,
    si,
    time_in_state,
    vel,
)
from forceskills.skills.grammar import GRAMMAR
from forceskills.skills.language import check_file

ROOT = Path(__file__).resolve().parents[2]


BASE = prog()


# ------------------------------------------------------------- constructs
def test_minimal_program_and_defaults() -> None:
    p = parse_program("state a:\n  Wait 0.5 s\nsuccess done\n", "my-prog.task")
    assert p == Program("my_prog", (State("a", Wait(0.5)), Success("done")), task="rel")


def test_program_task_params_poses_skills_states() -> None:
    text = """
    # a comment line
    program demo            # trailing comment
    task arm
    params p {
        v = 75 mm/s,  f = 1 N
        w = p.v                 # a parameter may name another one
    }
    pose home = { x = 10 mm, z = -2 cm, psi = 90 deg }
    pose seen from cell
    pose appr from cell default { z = 1 m }
    skill comp = Compliant x y [M = 0.2 kg, D = 15 Ns/m]
    skill ins = MoveAlong z [p.w]-comp          # paper style: no spaces around '-'
    state go:
        MoveTo home [v_max = 50 mm/s, a_max = 1 m/s2, j_max = 10 m/s3, tol = 0.2 mm, tol_rot = 0.5 deg]
    state look: MoveTo seen
    state near: MoveTo appr
    state push:
        ins
        until |Fz| >= p.f
        timeout 5 s goto failed
    state back:
        MoveAlong z [-p.v]
        until time >= 200 ms
    success done
    failure failed
    """
    p = parse_program(text, "demo.task")
    comp = Compliant(("x", "y"), mass=0.2, damping=15.0)
    expected = Program("demo", (
        State("go", MoveTo("home", v_max=si(50, "mm/s"), a_max=1.0, j_max=10.0, tol=si(0.2, "mm"),
                           tol_rot=si(0.5, "deg"))),
        State("look", MoveTo("seen")),
        State("near", MoveTo("appr")),
        State("push", MoveAlong("z", si(75, "mm/s")) + comp, (Until(abs(Fz) >= 1.0), Timeout(5, "failed"))),
        State("back", MoveAlong("z", -si(75, "mm/s")), (Until(time_in_state >= si(200, "ms")),)),
        Success("done"), Failure("failed"),
    ), (Pose("home", {"x": si(10, "mm"), "z": si(-2, "cm"), "psi": si(90, "deg")}),
        Pose("seen", from_cell=True), Pose("appr", {"z": 1.0}, from_cell=True)), task="arm")
    assert p == expected
    assert [x.name for x in p.poses] == ["appr", "home", "seen"]


def test_python_programs_resolve_bare_axes_with_their_task() -> None:
    """The checks of one axis named twice see through 'z' = 'rel.z' in the Python API too."""
    both = MoveAlong("rel.z", 0.001) + Compliant("z", mass=1.0, damping=1.0)
    guard = (Until(time_in_state >= 0.1),)
    with pytest.raises(ProgramError, match="state 'a': axis 'z' is named twice \\('rel.z' and 'z' are both "
                                           "'rel.z'.*in one instruction"):
        Program("p", (State("a", both, guard), Success("done")))
    assert Program("p", (State("a", both, guard), Success("done")), task="arm")  # then 'z' is 'arm.z'
    pose = Pose("p", {"z": -0.03, "rel.z": -0.02})
    with pytest.raises(ProgramError, match="pose 'p': axis 'rel.z' is named twice"):
        Program("p", (State("a", MoveTo("p")), Success("done")), poses=(pose,))
    with pytest.raises(ProgramError, match="state 'a': axis 'z' is named twice"):
        Program("p", (State("a", MoveTo("p") + MoveAlong("z", 0.001)), Success("done")),
                poses=(Pose("p", {"rel.z": -0.02}),))


def test_a_byte_order_mark_and_old_mac_line_ends_are_read(tmp_path: Path) -> None:
    """Before, a BOM was 'unexpected character' at 1:1 and CR-only line ends made the file one line."""
    text = "state a:\n  Wait 1 s\n  timeout 2 s goto done\nsuccess done\n"
    expected = parse_program(text, "t.task")
    assert parse_program("\ufeff" + text, "t.task") == expected
    assert parse_program(text.replace("\n", "\r"), "t.task") == expected
    bad = tmp_path / "bad.task"
    bad.write_bytes(("\ufeff" + text.replace("2 s", "2 N")).replace("\n", "\r").encode("utf-8"))
    assert [f"{d.line}:{d.col}" for d in check_file(bad)] == ["3:11"]


def test_wait_takes_its_duration_by_key_too() -> None:
    """The parameter table says the duration "may be written without its key": with its key it was refused."""
    for form in ("Wait 0.5 s", "Wait [0.5 s]", "Wait [duration = 0.5 s]", "Wait [duration = 500 ms]"):
        p = parse_program(f"state a:\n  {form}\nsuccess done\n", "w.task")
        assert p.states[0].skill == Wait(0.5), form
    for form in ("Wait 1 s [duration = 0.5 s]", "Wait [duration = 0.5 s, duration = 1 s]"):
        with pytest.raises(ProgramError, match="Wait takes one duration"):
            parse_program(f"state a:\n  {form}\nsuccess done\n", "w.task")


def test_every_builtin_skill() -> None:
    text = prog(
        instr="""ForceBounded -z [F_min = 0.2 N, F_max = 0.5 N, K_min = 1.3 N/mm, K_max = 1600 N/m,
                             speed = 1 mm/s, gamma = 0.1 m/s2, noise = 0.01 N, soft = 1000,
                             M = 0.5 kg, D = 40 Ns/m]
              - RotateAbout psi [+0.1 rad/s, v_max_rot = 30 deg/s, M_rot = 0.2 kg·m²/rad, D_rot = 50 N·m·s/rad]
              - Admittance x y phi [M = 0.5 kg, D = 40 Ns/m, M_rot = 0.2 kgm2/rad, D_rot = 50 Nms/rad]
              - Stop theta [a_max_rot = 2 rad/s2]""",
        extra="state g1:\n    OpenGripper leader\nstate g2:\n    CloseGripper follower\n"
              "state w1:\n    Wait 1 s\nstate w2:\n    Wait [250 ms]\nstate s:\n    Stop\n")
    p = parse_program(text, "t.task")
    a = p.state("a").skill
    assert isinstance(a, Motion)
    fb, rot, comp, stop = a.parts()
    assert fb == ForceBounded("z", 0.2, 0.5, 1300.0, 1600.0, direction=-1, speed=0.001, gamma=0.1, noise=0.01,
                              soft=1000.0, mass=0.5, damping=40.0)
    assert rot == RotateAbout("psi", 0.1, v_max_rot=si(30, "deg/s"), mass_rot=0.2, damping_rot=50.0)
    assert comp == Compliant(("x", "y", "phi"), mass=0.5, damping=40.0, mass_rot=0.2, damping_rot=50.0)
    assert stop == Stop(("theta",), a_max_rot=2.0)
    assert p.state("g1").skill == OpenGripper("leader")
    assert p.state("g2").skill == CloseGripper("follower")
    assert p.state("w1").skill == Wait(1.0)
    assert p.state("w2").skill == Wait(0.25)
    assert p.state("s").skill == Stop()
    assert a.label == "z:VAF - psi:VA - x:VA y:VA phi:VA - theta:V0"


def test_guards_signals_and_logic() -> None:
    text = prog(guards="""until (|Fz| >= 1 N or |F| > 2 N) and |T| < 0.1 Nm for 0.2 s goto b
    if Fx < -1 N or Tz > 0.05 Nm goto b
    if F(rel.y) >= 1 N and T(psi) <= 1 Nm and T(phi) > -1 Nm goto b
    if z >= 10 mm and rel.psi < 90 deg and dot(z) > 1 mm/s and |dot(psi)| < 1 deg/s goto b
    if |z| < 1 m and time > 1 s goto b""", extra="state b:\n    Wait 1 s\n")
    p = parse_program(text, "t.task")
    tr = p.state("a").transitions
    assert tr[0] == Until(((abs(Fz) >= 1.0) | (F_norm > 2.0)) & (T_norm < 0.1), "b", dwell=0.2)
    assert tr[1] == If((Fx < -1.0) | (Tz > 0.05), "b")
    assert tr[2] == If((F("rel.y") >= 1.0) & (T("psi") <= 1.0) & (T("phi") > -1.0), "b")
    assert tr[3] == If((pos("z") >= 0.01) & (pos("rel.psi") < si(90, "deg")) & (vel("z") > 0.001)
                       & (abs(vel("psi")) < si(1, "deg/s")), "b")
    assert tr[4] == If((abs(pos("z")) < 1.0) & (time_in_state > 1.0), "b")
    assert tr[5] == Timeout(9, "f")
    assert tr[0].describe() == "until (|Fz| >= 1 N or |F| > 2 N) and |T| < 0.1 Nm for 0.2 s"
    assert tr[3].describe().startswith("if z >= 0.01 m and rel.psi < 1.5708 rad and dot(z) > 0.001 m/s")


def test_units_are_converted_to_si_at_the_edge() -> None:
    cases = {"75 mm/s": 0.075, "75mm/s": 0.075, "0.1 m/s": 0.1, "1e2 mm/s": 0.1, ".5 m/s": 0.5}
    for q, v in cases.items():
        p = parse_program(prog(instr=f"MoveAlong z [{q}]"), "t.task")
        assert p.state("a").skill == MoveAlong("z", v), q
    p = parse_program(prog(instr="RotateAbout psi [5.7 deg/s]"), "t.task")
    assert p.state("a").skill.speed == si(5.7, "deg/s") == 5.7 * (math.pi / 180)  # type: ignore[union-attr]


def test_sequential_default_and_completion() -> None:
    text = """state a:
        MoveTo p
    state b:
        Stop
    state c:
        MoveAlong z [1 mm/s]
        until time >= 1 s
    success done
    pose p = { z = 0 mm }"""
    p = parse_program(text, "t.task")
    assert p.state("a").sequential and p.state("b").sequential and p.state("c").sequential
    assert p.next_state("a") == p.state("b")


def test_includes_bring_definitions_not_states(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "defs.task").write_text(
        "program lib\nparams lp { v = 5 mm/s }\npose lp_home = { z = 1 mm }\n"
        "skill slow = MoveAlong z [lp.v]\nstate ignored:\n  Wait 1 s\nsuccess ok\n")
    (tmp_path / "main.task").write_text(
        'include "lib/defs.task"\nstate a:\n  slow\n  until |Fz| > 1 N\nstate b:\n  MoveTo lp_home\nsuccess done\n')
    p = load_program(tmp_path / "main.task")
    assert [s.name for s in p.states] == ["a", "b", "done"]
    assert p.state("a").skill == MoveAlong("z", 0.005)
    assert p.poses == (Pose("lp_home", {"z": 0.001}),)


def test_include_errors(tmp_path: Path) -> None:
    (tmp_path / "a.task").write_text('include "b.task"\nstate s:\n  Wait 1 s\nsuccess d\n')
    (tmp_path / "b.task").write_text('include "a.task"\nparams x { y = 1 Q }\n')
    errs = check_file(tmp_path / "a.task")
    msgs = [str(d) for d in errs]
    assert any(m.endswith("b.task:1:9: include cycle: 'a.task' includes itself (directly or not)") for m in msgs)
    assert any("b.task:2:16: unknown unit 'Q'" in m for m in msgs)
    (tmp_path / "c.task").write_text('include "nope.task"\ninclude "x.txt"\nstate s:\n  Wait 1 s\nsuccess d\n')
    msgs = [f"{d.line}:{d.col}: {d.message}" for d in check_file(tmp_path / "c.task")]
    assert msgs[0].startswith("1:9: cannot include 'nope.task'")
    assert msgs[1] == "2:9: included files are task programs ending in .task, got 'x.txt'"


def test_docs_paste_the_grammar() -> None:
    doc = (ROOT / "docs" / "language.md").read_text()
    assert GRAMMAR.strip() in doc


# ------------------------------------------------------------------ errors
ERROR_CASES = [
    # syntax
    ("state a\n    ⟪Wait 1 s\nsuccess done\n", r"syntax error: unexpected name 'Wait'; expected ':'"),
    (prog(instr="MoveAlong z [10 mm/s] ⟪@"), r"unexpected character '@'"),
    (prog(instr="MoveAlong z [10 mm/s", guards="⟪until |Fz| >= 1 N"),
     r"syntax error: unexpected 'until'; expected one of ',', ']'"),
    (prog(instr="Stop z ⟪-Compliant x [M = 1 kg, D = 1 Ns/m]"), r"Stop takes no signed axis.*' - Compliant'"),
    # units
    (prog(instr="MoveAlong z [⟪10]"), r"^missing unit: MoveAlong speed expects a speed \(mm/s, m/s\)$"),
    (prog(instr="MoveAlong z [⟪10 mm/min]"), r"unknown unit 'mm/min'"),
    (prog(instr="MoveAlong z [⟪10 N]"), r"^wrong unit: MoveAlong speed expects a speed \(mm/s, m/s\), got 'N' "
                                        r"\(a force\)$"),
    (prog(defs="params p { f = 1 N }", instr="MoveAlong z [⟪p.f]"),
     r"wrong unit: MoveAlong speed expects a speed .*parameter 'p.f' is a force"),
    (prog(defs="params p { f = ⟪1 }"), r"missing unit: parameter 'p.f'"),
    (prog(instr="ForceBounded z [F_min = 0.1 N, F_max = 1 N, K_min = 1 N/m, K_max = 2 N/m, soft = ⟪2 N]"),
     r"ForceBounded soft is a plain number: it takes no unit"),
    (prog(instr="MoveAlong z [⟪1e999 mm/s]"), r"number out of range"),
    # axes
    (prog(instr="MoveAlong ⟪w [1 mm/s]"), r"unknown axis 'w'"),
    (prog(instr="MoveAlong ⟪psi [1 mm/s]"), r"MoveAlong needs a linear axis, 'psi' is not; use RotateAbout"),
    (prog(instr="RotateAbout ⟪z [1 rad/s]"), r"RotateAbout needs an angular axis"),
    (prog(instr="⟪MoveAlong z x [1 mm/s]"), r"MoveAlong takes exactly one axis, got 2"),
    (prog(instr="Compliant ⟪-x [M = 1 kg, D = 1 Ns/m]"), r"Compliant takes no signed axis '-x'"),
    (prog(instr="Compliant x ⟪x [M = 1 kg, D = 1 Ns/m]"), r"axis 'x' named twice"),
    (prog(instr="MoveAlong z [1 mm/s] - ⟪Compliant z [M = 1 kg, D = 1 Ns/m]"),
     r"axis 'z' is commanded twice in one instruction \(MoveAlong and Compliant\)"),
    (prog(defs="pose p = { z = 1 mm }", instr="MoveTo p - ⟪MoveAlong z [1 mm/s]"), r"axis 'z' is commanded twice"),
    # a bare name is the primary task's: 'z' is 'rel.z' (and 'arm.z' after 'task arm')
    (prog(instr="MoveAlong rel.z [1 mm/s] - ⟪Compliant z [M = 1 kg, D = 1 Ns/m]"),
     r"axis 'z' is commanded twice in one instruction \(MoveAlong and Compliant\) \('rel.z' and 'z' are both "
     r"'rel.z': bare axis names are the primary task's\)"),
    (prog(instr="Stop z - ⟪Stop rel.z"), r"axis 'rel.z' is commanded twice .*'z' and 'rel.z' are both 'rel.z'"),
    ("task arm\nstate s:\n  Stop z - ⟪Stop arm.z\nsuccess done\n", r"are both 'arm.z'"),
    (prog(defs="pose p = { z = 1 mm, ⟪rel.z = 2 mm }"), r"pose 'p' gives 'rel.z' twice \('z' and 'rel.z'"),
    (prog(defs="pose p = { rel.z = 1 mm }", instr="MoveTo p - ⟪MoveAlong z [1 mm/s]"),
     r"axis 'z' is commanded twice"),
    (prog(instr="MoveAlong ⟪5 mm [1 mm/s]"), r"MoveAlong expects an axis"),
    # reserved words name nothing (before, each of these checked ok)
    ("state ⟪success:\n  Wait 1 s\nsuccess done\n", r"^'success' is a reserved word: it cannot name a state$"),
    ("skill ⟪timeout = Wait 1 s\nstate a:\n  Wait 1 s - timeout\nsuccess done\n",
     r"^'timeout' is a reserved word: it cannot name a skill$"),
    (prog(defs="params ⟪and { x = 1 s }"), r"'and' is a reserved word: it cannot name a parameter block"),
    (prog(defs="params p { ⟪for = 1 s }"), r"'for' is a reserved word: it cannot name a parameter"),
    (prog(defs="pose ⟪default = { z = 1 mm }"), r"'default' is a reserved word: it cannot name a pose"),
    ("program ⟪state\nstate a:\n  Wait 1 s\nsuccess done\n", r"'state' is a reserved word: it cannot name a program"),
    ("task ⟪for\nstate a:\n  Wait 1 s\nsuccess done\n", r"'for' is a reserved word: it cannot name a task"),
    # arguments and ranges
    (prog(instr="⟪Compliant x [D = 1 Ns/m]"), r"Compliant on linear axes needs M \(kg\) and D \(Ns/m\)"),
    (prog(instr="⟪Compliant psi [M = 1 kg, D = 1 Ns/m]"), r"Compliant on angular axes needs M_rot"),
    (prog(instr="Compliant x [M = 1 kg, D = 1 Ns/m, ⟪M_rot = 1 kgm2/rad, ⟪D_rot = 1 Nms/rad]"),
     r"applies to angular axes \(phi theta psi\), and none is named"),
    (prog(instr="Compliant x [M = ⟪-1 kg, D = 1 Ns/m]"), r"out of range: Compliant M must be positive, got -1"),
    (prog(instr="Compliant x [M = 1 kg, D = ⟪0 Ns/m]"), r"out of range: Compliant D must be positive"),
    (prog(instr="ForceBounded +z [F_min = 0.5 N, F_max = ⟪0.2 N, K_min = 1300 N/m, K_max = 1600 N/m]"),
     r"out of range: ForceBounded needs F_min < F_max, got \[0.5, 0.2\]"),
    (prog(instr="ForceBounded +z [F_min = 0.2 N, F_max = ⟪0.2 N, K_min = 1300 N/m, K_max = 1600 N/m]"),
     r"F_min < F_max"),
    (prog(instr="ForceBounded +z [F_min = ⟪-0.2 N, F_max = 0.5 N, K_min = 1300 N/m, K_max = 1600 N/m]"),
     r"ForceBounded F_min must be >= 0"),
    (prog(instr="ForceBounded +z [F_min = 0.2 N, F_max = 0.5 N, K_min = 1600 N/m, K_max = ⟪1300 N/m]"),
     r"needs K_min <= K_max"),
    (prog(instr="ForceBounded +z [F_min = 0.2 N, F_max = 0.5 N, K_min = ⟪0 N/m, K_max = 1300 N/m]"),
     r"ForceBounded K_min must be positive"),
    (prog(instr="⟪ForceBounded +z [F_min = 0.2 N, F_max = 0.5 N, K_max = 1300 N/m]"), r"ForceBounded needs K_min"),
    (prog(instr="ForceBounded +psi [F_min = 0.2 Nm, F_max = ⟪0.5 N, K_min = 1 Nm/rad, K_max = 2 Nm/rad]"),
     r"F_max expects a torque"),
    (prog(instr="⟪ForceBounded +z [F_min = 0.2 N, F_max = 0.3 N, K_min = 1 N/m, K_max = 2 N/m, noise = 0.1 N]"),
     r"narrower than the uncertainty"),
    (prog(instr="MoveAlong z [⟪0 mm/s]"), r"MoveAlong speed must not be zero \(to stop, use Stop\)"),
    (prog(instr="MoveAlong z [100 mm/s, v_max = ⟪50 mm/s]"), r"speed 0.1 exceeds v_max 0.05"),
    (prog(instr="MoveAlong z [1 mm/s, ⟪v_max_rot = 1 rad/s]"), r"unknown argument 'v_max_rot' for MoveAlong"),
    (prog(instr="MoveAlong z [1 mm/s, ⟪M = 1 kg]"), r"M needs D too"),
    (prog(instr="⟪MoveAlong z"), r"MoveAlong needs a speed"),
    (prog(instr="Compliant x [M = 1 kg, D = 1 Ns/m, ⟪Mass = 1 kg]"), r"unknown argument 'Mass' for Compliant"),
    (prog(instr="Compliant x [M = 1 kg, D = 1 Ns/m, ⟪M = 2 kg]"), r"argument 'M' given twice"),
    (prog(instr="Compliant x [⟪1 kg]"), r"Compliant takes no positional argument"),
    (prog(instr="MoveAlong z [1 mm/s, ⟪2 mm/s]"), r"MoveAlong takes one positional argument \(speed\)"),
    (prog(instr="Stop x [⟪a_max_rot = 1 rad/s2]"), r"a_max_rot applies to angular axes"),
    (prog(instr="Stop [a_max = ⟪-1 m/s2]"), r"Stop a_max must be positive"),
    (prog(instr="MoveTo p [tol = ⟪0 mm]", defs="pose p = { z = 1 mm }"), r"MoveTo tol must be positive"),
    (prog(instr="⟪MoveTo"), r"MoveTo takes one pose name"),
    (prog(instr="MoveTo ⟪nowhere"), r"unknown pose 'nowhere'"),
    (prog(instr="⟪OpenGripper"), r"OpenGripper takes one gripper name"),
    (prog(instr="⟪CloseGripper left [1 s]"), r"CloseGripper takes no arguments"),
    (prog(instr="⟪Wait"), r"Wait takes one duration"),
    (prog(instr="Wait ⟪-1 s"), r"Wait duration must be positive"),
    (prog(instr="Wait ⟪1 mm"), r"Wait duration expects a time"),
    # skills and parameters
    (prog(instr="⟪MoveAlng z [1 mm/s]"), r"unknown skill 'MoveAlng'; built-in skills: MoveTo, MoveAlong"),
    (prog(defs="skill c = Wait 1 s", instr="⟪c z"), r"skill 'c' is a defined skill: it takes no axes or arguments"),
    (prog(defs="skill c = d\nskill d = ⟪c", instr="c"), r"skill 'c' is defined in terms of itself"),
    (prog(defs="skill ⟪Stop = Wait 1 s"), r"'Stop' is a built-in skill"),
    (prog(defs="skill c = Wait 1 s\nskill ⟪c = Wait 2 s"), r"duplicate skill name 'c' \(first at t.task:2:7\)"),
    (prog(defs="params p { v = 1 mm/s }", instr="MoveAlong z [⟪p.nope]"), r"unknown parameter 'p.nope'"),
    (prog(defs="params p { speed = 1 mm/s }", instr="MoveAlong z [⟪speed]"),
     r"unknown parameter 'speed' in MoveAlong speed; did you mean 'p.speed'\?"),
    (prog(defs="params p { v = 1 mm/s\n  ⟪v = 2 mm/s }"), r"duplicate parameter 'p.v'"),
    (prog(defs="params p { v = 1 mm/s }\nparams ⟪p { w = 1 mm/s }"), r"duplicate parameter block 'p'"),
    (prog(defs="params p { v = ⟪p.v }"), r"parameter 'p.v' is defined in terms of itself"),
    # poses
    (prog(defs="pose p = { z = 1 mm }\npose ⟪p = { z = 2 mm }"), r"duplicate pose name 'p'"),
    (prog(defs="pose p = { ⟪w = 1 mm }"), r"unknown axis 'w'"),
    (prog(defs="pose p = { z = 1 mm, ⟪z = 2 mm }"), r"pose 'p' gives 'z' twice"),
    (prog(defs="pose p = { x = ⟪1 deg }"), r"pose 'p' component 'x' expects a length"),
    (prog(defs="pose p = { psi = ⟪1 mm }"), r"pose 'p' component 'psi' expects an angle"),
    (prog(defs="pose ⟪p = { }"), r"pose 'p' has no values"),
    # guards
    (prog(guards="until ⟪Fw > 1 N"), r"unknown signal 'Fw'"),
    (prog(guards="until |Fz| >= ⟪1 Nm"), r"the threshold of \|Fz\| expects a force \(N\), got 'Nm' \(a torque\)"),
    (prog(guards="until |Tz| >= ⟪1 N"), r"expects a torque"),
    (prog(guards="until dot(z) >= ⟪1 mm"), r"the threshold of dot\(z\) expects a speed"),
    (prog(guards="until time >= ⟪1 N"), r"the threshold of time expects a time"),
    (prog(guards="until ⟪F > 1 N"), r"'F' alone is not a signal: write \|F\|"),
    (prog(guards="until F(⟪psi) > 1 N"), r"F\(psi\): 'psi' is angular"),
    (prog(guards="until T(⟪z) > 1 Nm"), r"T\(z\): 'z' is linear"),
    (prog(guards="until ⟪v(z) > 1 mm/s"), r"unknown signal function 'v'"),
    (prog(guards="until dot(⟪q) > 1 mm/s"), r"unknown axis 'q'"),
    (prog(guards="until |Fz| >= ⟪-1 N"), r"\|Fz\| is never negative"),
    (prog(guards="until |Fz| >= 1 N for ⟪0 s"), r"'for' duration must be positive"),
    (prog(guards="until |Fz| >= 1 N goto ⟪nowhere"), r"transition to undefined state 'nowhere'"),
    (prog(guards="if |Fz| >= 1 N goto ⟪x.y"), r"state names cannot contain '.'"),
    (prog(guards="timeout ⟪0 s goto f"), r"timeout must be positive"),
    (prog(guards="timeout ⟪5 mm goto f"), r"timeout expects a time"),
    # states
    (prog(guards="until |Fz| >= 1 N goto done", extra="state ⟪lonely:\n    Wait 1 s\n"),
     r"state 'lonely' is unreachable"),
    (prog(guards="until |Fz| >= 1 N goto b", extra="state ⟪b:\n    MoveAlong z [1 mm/s]\n"),
     r"state 'b' never ends"),
    ("state a:\n  Wait 1 s\n  timeout 2 s goto done\nsuccess done\nstate ⟪b:\n  Wait 1 s\n",
     r"state 'b' continues to the next state, but it is the last one"),
    (prog(extra="state ⟪a:\n    Wait 1 s\n"), r"duplicate state name 'a'"),
    ("success ⟪done\nstate a:\n  Wait 1 s\n", r"the first state 'done' is terminal"),
    ("program ⟪t\nstate a:\n  Wait 1 s\n  timeout 1 s goto f\nfailure f\n", r"the program has no success state"),
    ("program t\nprogram ⟪u\n" + BASE.split("\n", 1)[1], r"duplicate 'program' declaration"),
    ("task a\ntask ⟪b\n" + BASE, r"duplicate 'task' declaration"),
    ("state ⟪a.b:\n  Wait 1 s\nsuccess d\n", r"state names cannot contain '.'"),
    ("⟪\n", r"the program has no states"),
    ("⟪state a:\n  Wait 1 s\n", r"the program has no success state"),
    ("state a⟪:\n  ", r"syntax error: unexpected end of the declaration; expected a name"),
    # names
    (prog(defs="params ⟪a.b { v = 1 mm/s }"), r"parameter block names cannot contain '.'"),
    (prog(defs="params p { ⟪a.b = 1 N }"), r"parameter names cannot contain '.'"),
    (prog(defs="pose ⟪a.b = { x = 1 mm }"), r"pose names cannot contain '.'"),
    (prog(defs="skill ⟪a.b = Wait 1 s"), r"skill names cannot contain '.'"),
    ("program ⟪a.b\n" + BASE.split("\n", 1)[1], r"program names cannot contain '.'"),
    (prog(instr="⟪OpenGripper a.b"), r"OpenGripper takes one gripper name"),
    (prog(instr="Wait 1 s [⟪d = 1 s]"), r"Wait takes only a duration"),
    (prog(guards="until |⟪q(z)| > 1 N"), r"unknown signal function 'q'"),
]


@pytest.mark.parametrize("src,pattern", ERROR_CASES, ids=[f"{k:03d}" for k in range(len(ERROR_CASES))])
def test_checker_error_is_located(src: str, pattern: str) -> None:
    assert_error_at(src, pattern)


def test_every_error_is_reported_not_only_the_first() -> None:
    src = """program many
params p {
  v = ⟪75
  f = 1 N
}
pose a = { x = 1 mm, ⟪w = 2 mm }
state s1:
   MoveAlong z [⟪p.f] - ⟪Bogus x
   until |Fz| >= ⟪1 mm goto ⟪nowhere
state s2 :⟪: oops
state s3:
   ForceBounded +z [F_min = 0.5 N, F_max = ⟪0.2 N, K_min = 1300 N/m, K_max = 1600 N/m]
   until time >= 1 s
success ok
"""
    text, locs = located(src)
    errs = diagnostics(text, "many.task")
    got = {(d.line, d.col) for d in errs}
    assert set(locs) <= got, (locs, [str(d) for d in errs])
    # a broken state declaration does not make others unreachable or undefined
    assert not any("unreachable" in d.message for d in errs)
    assert [d.line for d in errs] == sorted(d.line for d in errs)


def test_a_reserved_name_is_one_error_not_a_cascade(tmp_path: Path) -> None:
    path = tmp_path / "kw.task"
    path.write_text("skill timeout = Wait 1 s\nparams p { for = 1 s }\nstate a:\n  Wait p.for - timeout\n"
                    "  timeout 2 s goto done\nsuccess done\n")
    assert [f"{d.line}:{d.col}: {d.message}" for d in check_file(path)] == [
        "1:7: 'timeout' is a reserved word: it cannot name a skill",
        "2:12: 'for' is a reserved word: it cannot name a parameter",
    ]


def test_broken_declaration_suppresses_cascades() -> None:
    text = "state a:\n  Wait 1 s\n  until |Fz| > 1 N goto b\nstate b  Wait 1 s\nsuccess d\n"
    errs = diagnostics(text)
    assert len(errs) == 1 and errs[0].message.startswith("syntax error")


# --------------------------------------------------------------------- CLI
def test_cli_check_exit_codes_and_format(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.task"
    good.write_text(BASE)
    bad = tmp_path / "bad.task"
    bad.write_text(prog(instr="MoveAlong z [10]", guards="until |Fz| >= 1 mm"))
    assert main(["check", str(good)]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == f"{good}: ok" and not out.err
    assert main(["check", str(bad), str(good), str(tmp_path / "missing.task"), str(tmp_path / "x.txt")]) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert lines == [
        f"{bad}:4:18: missing unit: MoveAlong speed expects a speed (mm/s, m/s)",
        f"{bad}:5:19: wrong unit: the threshold of |Fz| expects a force (N), got 'mm' (a length)",
        f"{tmp_path / 'missing.task'}:1:1: cannot read file: No such file or directory",
        f"{tmp_path / 'x.txt'}:1:1: task programs are files ending in .task",
    ]
    assert out.out.strip() == f"{good}: ok"
    assert "Traceback" not in out.err


def test_cli_check_shipped_examples(capsys: pytest.CaptureFixture[str]) -> None:
    files = sorted(str(p) for p in (ROOT / "examples").glob("*.task"))
    assert len(files) >= 3
    assert main(["check", "-q", *files]) == 0
    assert capsys.readouterr().out == ""


def test_load_program_errors(tmp_path: Path) -> None:
    with pytest.raises(ProgramError, match="ending in .task"):
        load_program(tmp_path / "x.txt")
    p = tmp_path / "bin.task"
    p.write_bytes(b"\xff\xfe state")
    with pytest.raises(ProgramError, match="not UTF-8"):
        load_program(p)
    e = pytest.raises(ProgramError, parse_program, prog(instr="MoveAlong z [10]", guards="until z > 1 N"), "t.task")
    assert len(e.value.errors) == 2 and "and 1 more error" in str(e.value)
    assert e.value.report().count("\n") == 1


def test_program_modes_match_the_axis_commands() -> None:
    """The language's modes are the controller's: V at the speed, admittance, force bound."""
    from forceskills.skills.executor import _Ctx  # noqa: PLC2701 - white-box check of the plan

    class FakeController:
        axis_names = ["rel.x", "rel.y", "rel.z", "rel.phi", "rel.theta", "rel.psi"]

    p = parse_program(prog(instr="ForceBounded +z [F_min = 0.2 N, F_max = 0.5 N, K_min = 1300 N/m, "
                                 "K_max = 1600 N/m] - RotateAbout psi [0.1 rad/s] - Compliant x [M = 1 kg, "
                                 "D = 2 Ns/m]"), "t.task")
    ctx = _Ctx(p, FakeController())  # type: ignore[arg-type]
    cmds = {}
    for part in p.state("a").skill.parts():  # type: ignore[union-attr]
        cmds.update(part.plan(ctx).commands)
    assert cmds[2].mode is Mode.V and cmds[2].target == 0.0 and cmds[2].force_bound.f_max == 0.5
    assert cmds[5].mode is Mode.V and cmds[5].target == 0.1 and cmds[5].label == "V"
    assert cmds[0].label == "VA" and cmds[0].admittance.mass == 1.0
    assert isinstance(p.state("a").transitions[0].guard, Compare)
    assert p.state("a").transitions[0].guard.signal == Signal("wrench", "z", True)
    assert Tz == Signal("wrench", "psi")
