"""Plausible magnitudes of every quantity of the task language, each violation located
(issue 16, "Inputs": the checker accepted F_max = 1e30 N, M = 1e-300 kg, MoveAlong z [1e30 mm/s]).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from language_helpers import assert_error_at, diagnostics, prog

from forceskills.skills import ProgramError, load_program, parse_program

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FB = "ForceBounded +z [F_min = 0.2 N, F_max = {F_max}, K_min = {K_min}, K_max = 1600 N/m{extra}]"


def fb(F_max: str = "0.5 N", K_min: str = "1300 N/m", extra: str = "") -> str:
    return FB.format(F_max=F_max, K_min=K_min, extra=extra)


CASES = [
    (prog(instr=fb(F_max="⟪1e30 N")),
     r"^out of range: ForceBounded F_max 1e\+30 N is implausible \(at most 10000 N"),
    (prog(instr="Compliant x [M = ⟪1e-300 kg, D = 15 Ns/m]"),
     r"^out of range: Compliant M 1e-300 kg is implausible \(at least 0.001 kg"),
    (prog(instr="MoveAlong z [⟪1e30 mm/s]"),
     r"^out of range: MoveAlong speed 1e\+27 m/s is implausible \(at most 10 m/s"),
    (prog(instr="MoveAlong z [⟪1e-9 mm/s]"),
     r"MoveAlong speed 1e-12 m/s is implausible \(at least 1e-06 m/s"),
    (prog(instr="RotateAbout psi [⟪1e6 rad/s]"), r"RotateAbout speed 1e\+06 rad/s is implausible"),
    (prog(instr=fb(K_min="⟪1e-9 N/m")), r"ForceBounded K_min 1e-09 N/m is implausible"),
    (prog(instr=fb(extra=", soft = ⟪1e30")), r"ForceBounded soft must be in \[1e-06, 1e\+06\]"),
    (prog(instr=fb(extra=", soft = ⟪1e9")), r"soft must be in .*\(above, the stage-1 QP is too ill-conditioned"),
    (prog(instr=fb(extra=", gamma = ⟪1e30 m/s2")), r"ForceBounded gamma 1e\+30 m/s2 is implausible"),
    (prog(instr=fb(extra=", noise = ⟪1e5 N")), r"ForceBounded noise 100000 N is implausible"),
    (prog(instr="Stop z [a_max = ⟪1e-300 m/s2]"), r"Stop a_max 1e-300 m/s2 is implausible"),
    (prog(instr="MoveTo p [tol = ⟪1 m]", defs="pose p = { z = 1 mm }"),
     r"MoveTo tol 1 m is implausible \(at most 0.1 m"),
    (prog(instr="MoveTo p [v_max = ⟪1e-300 m/s]", defs="pose p = { z = 1 mm }"), r"MoveTo v_max 1e-300 m/s"),
    (prog(instr="Wait ⟪1e30 s"), r"Wait duration 1e\+30 s is implausible"),
    (prog(defs="params p { f = ⟪1e30 N }"), r"^out of range: parameter 'p.f' 1e\+30 N is implausible"),
    (prog(defs="params p { m = 1e-300 kg }", instr="Compliant x [M = ⟪p.m, D = 15 Ns/m]"),
     r"Compliant M 1e-300 kg is implausible"),
    (prog(defs="pose p = { z = ⟪1e30 mm }"), r"pose 'p' component 'z' 1e\+27 m is implausible"),
    (prog(defs="pose p = { psi = ⟪1e5 deg }"), r"pose 'p' component 'psi' 1745.33 rad is implausible"),
    (prog(guards="until |Fz| >= ⟪1e30 N"), r"the threshold of \|Fz\| 1e\+30 N is implausible"),
    (prog(guards="until dot(z) >= ⟪1e30 mm/s"), r"the threshold of dot\(z\) 1e\+27 m/s is implausible"),
    (prog(guards="until |Fz| >= 1 N for ⟪1e-9 s"),
     r"'for' duration 1e-09 s is implausible \(at least 0.0001 s"),
    (prog(guards="timeout ⟪1e30 s goto f"), r"timeout 1e\+30 s is implausible"),
]


@pytest.mark.parametrize("src,pattern", CASES, ids=[f"{k:02d}" for k in range(len(CASES))])
def test_implausible_quantities_are_located_errors(src: str, pattern: str) -> None:
    assert_error_at(src, pattern)


def test_a_parameter_implausible_at_its_definition_is_reported_once() -> None:
    errs = diagnostics(prog(defs="params p { f = 1e30 N }", instr=fb(F_max="p.f")))
    assert [d.message for d in errs if "implausible" in d.message] == [
        "out of range: parameter 'p.f' 1e+30 N is implausible (at most 10000 N; a unit slip?)"]


def test_plausible_extremes_pass() -> None:
    p = parse_program(prog(instr="MoveAlong z [1e-3 mm/s] - Compliant x [M = 1 g, D = 1e-3 Ns/m]",
                           guards="until |Fz| >= 1e4 N"), "t.task")
    assert p.state("a").skill is not None


def test_an_override_is_checked_where_the_parameter_is_used() -> None:
    with pytest.raises(ProgramError) as ei:
        load_program(EXAMPLES / "plunger_insertion.task", {"ins.speed": 1e9})
    (d,) = [d for d in ei.value.errors if "implausible" in d.message]
    assert d.message.startswith("out of range: MoveAlong speed 1e+09 m/s is implausible")
    assert d.file.endswith("plunger_insertion.task") and d.line > 1
