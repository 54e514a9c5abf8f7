"""The shipped programs written both ways are the same Program (issue 4: "Every program can
also be built with the Python API, and the two are equivalent").

``examples/*.task`` parsed by the language equals the program built by
:mod:`forceskills.skills.shipped` with the Python API: dataclass equality,
floats converted by the same :func:`~forceskills.skills.units.si`.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from forceskills.analysis.admittance_tuning import is_stable
from forceskills.control.commands import DEFAULT_LINEAR_LIMITS, Limits
from forceskills.skills import load_program
from forceskills.skills.shipped import CAP, INS, SHIPPED, cap_rotation, pipette, plunger_insertion

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_task_file_equals_python_api(name: str) -> None:
    parsed = load_program(EXAMPLES / name)
    built = SHIPPED[name]()
    assert parsed == built
    assert hash(parsed) == hash(built)


def test_every_example_has_a_python_twin() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.task")) == sorted(SHIPPED)


def _braking_distance(v0: float, v1: float, limits: Limits) -> float:
    """Distance of Ruckig's jerk-limited velocity change v0 -> v1 from zero acceleration (the generator's)."""
    from ruckig import ControlInterface, InputParameter, Ruckig, Trajectory

    inp = InputParameter(1)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v0], [0.0]
    inp.target_velocity, inp.target_acceleration = [v1], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [limits.v_max], [limits.a_max], [limits.j_max]
    tr = Trajectory(1)
    Ruckig(1).calculate(inp, tr)
    return float(tr.at_time(tr.duration)[0][0])


def test_paper_parameters() -> None:
    """Sections 6.3 and 7.3, in SI, and the departures docs/simulation.md documents."""
    assert (INS.speed, INS.M_rot, INS.D_rot, INS.f_up, INS.f_down, INS.settle) == (0.075, 0.1, 15.0, 1.0, 0.5, 0.2)
    # the insertion's lateral admittance, chosen by (A.7) for the bore's entry (8.75 kN/m measured) instead
    # of the paper's M = 0.2 kg, D = 15 N s/m, which (A.7) rejects there
    assert (INS.M, INS.D) == (0.5, 150.0)
    assert is_stable(INS.M, INS.D, 8750.0, 0.004, loop="paper")
    assert not is_stable(0.2, 15.0, 8750.0, 0.004, loop="paper")
    # the last millimetres at 10 mm/s: they start 6 mm before the bottom (1 mm beyond z_bottom), more than the
    # 75 -> 10 mm/s braking within the controller's default limits takes: 4.89 mm, jerk-limited (Ruckig's
    # own profile; the jerk-free (v0² - v1²)/2a = 2.76 mm this test computed before ignored the jerk limit)
    braking = _braking_distance(INS.speed, INS.v_seat, DEFAULT_LINEAR_LIMITS)
    assert braking == pytest.approx(4.89e-3, abs=1e-5)
    assert INS.v_seat == 0.01 and braking < (INS.z_bottom + 0.001) - INS.z_seat
    assert (CAP.speed, CAP.M, CAP.M_rot, CAP.D, CAP.D_rot) == (0.001, 0.5, 0.2, 40.0, 50.0)
    assert (CAP.F_min, CAP.F_max, CAP.K_min, CAP.K_max) == (0.2, 0.5, 1300.0, 1600.0)
    # the one departure: the paper switches at 0.5 N = F_max, on the bound (docs/simulation.md)
    assert CAP.f_switch == 0.4
    assert (CAP.screw_speed, CAP.tau_thr) == (0.1, 0.05)


def test_fig6_mode_tables() -> None:
    """The per-variable modes of Fig. 6 (P, V, A, F) as the programs set them."""
    ins = {r["state"]: r for r in plunger_insertion().mode_table()}
    assert {k: v for k, v in ins["approach"].items() if k != "state"} == dict.fromkeys(
        ["x", "y", "z", "phi", "theta"], "P")
    assert ins["insert"]["z"] == "V" and all(ins["insert"][a] == "A" for a in ("x", "y", "phi", "theta"))
    assert ins["contact"]["z"] == "V→0" and ins["seat"]["z"] == "V"
    assert ins["stopping"]["z"] == "VF"  # the paper's V→0, force-bounded on the bottom
    cap = {r["state"]: r for r in cap_rotation().mode_table()}
    assert cap["contact"]["z"] == "V" and all(cap["contact"][a] == "A" for a in ("x", "y", "phi", "theta", "psi"))
    assert cap["screw"]["z"] == "VF" and cap["screw"]["psi"] == "V"
    assert all(cap["screw"][a] == "A" for a in ("x", "y", "phi", "theta"))
    assert cap["stopping"]["psi"] == "V→0"
    full = pipette()
    names = [s.name for s in full.states]
    assert names[:8] == ["approach_insertion", "insert", "ins_contact", "seat", "stop_insertion", "back_off", "retry",
                         "release_plunger"]
    assert names.index("grasp_cap") < names.index("align_cap") < names.index("cap_contact")
    assert {p.name for p in full.poses} == {"appr_ins", "cap_pregrasp", "cap_grasp", "cap_lift", "cap_aligned",
                                            "cap_approach"}
