"""The paper's experiments on the simulated YuMi (issue: the pipette in MuJoCo, sections 6-8).

Every run here is a real MuJoCo simulation of the shipped programs with the
wrench estimated by the momentum observer; the true contact forces come from
MuJoCo and are used for the assertions only.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from forceskills.scenarios import run_scenario

pytestmark = pytest.mark.mujoco


def _peg(**kw: float | str) -> dict:
    return run_scenario("peg-in-hole", kw)


def _states(rep: dict) -> list[str]:
    return [e["state"] for e in rep["trace"]]


def test_peg_in_hole_nominal() -> None:
    rep = _peg()
    m = rep["metrics"]
    assert rep["success"] and m["inserted"]
    # the paper: about 1.25 s of compliant insertion at 75 mm/s; here 1.45 s (the last 6 mm slower)
    assert 1.0 <= m["insertion_time_s"] <= 2.0
    assert _states(rep) == ["approach", "insert", "seat", "stopping", "release", "done"]
    assert math.isfinite(m["force_estimate_rmse_N"])
    # the bottom met at 10 mm/s (28 N at the paper's 75 mm/s), the press force-bounded to [1, 3] N
    assert 1.0 < m["bottom_impact_N"] < 15.0 and m["peak_force_N"] == max(m["bottom_impact_N"],
                                                                         m["bottom_press_max_N"],
                                                                         m["misalignment_force_max_N"])
    assert 0.5 <= m["press_at_release_N"] <= 3.5
    assert m["insertion_recoveries"] == 0
    assert 0.0 <= m["overshoot_mm"] < 1.0
    assert m["residual_press_N"] < 5.0


@pytest.mark.parametrize("offsets", [{"x_offset_mm": 2.0}, {"x_offset_mm": -2.0},
                                     {"phi_offset_deg": 3.0}, {"phi_offset_deg": -3.0},
                                     {"x_offset_mm": 2.0, "phi_offset_deg": 3.0}],
                         ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_peg_in_hole_with_offsets(offsets: dict) -> None:
    rep = _peg(**offsets)
    m = rep["metrics"]
    assert rep["success"] and m["inserted"], rep["trace"]
    assert m["bottom_impact_N"] < 15.0 and m["insertion_time_s"] < 2.5


def test_the_reference_is_the_papers_program() -> None:
    """examples/reference/paper_plunger_insertion.task, the baseline of the comparison campaigns, is
    Fig. 6(a) with 6.3's parameters: four skill states, the 1 N / 0.5 N hysteresis, M = 0.2 kg, D = 15 N s/m."""
    from forceskills.scenarios.assembly_scenarios import EXAMPLES
    from forceskills.skills import load_program

    prog = load_program(EXAMPLES / "reference" / "paper_plunger_insertion.task")
    assert [st.name for st in prog.states] == ["approach", "insert", "stopping", "release", "done", "failed"]
    insert = prog.states[1]
    assert "|Fz| >= 1 N" in insert.transitions[0].describe()
    assert "|Fz| < 0.5 N" in prog.states[2].transitions[0].describe()
    from dataclasses import replace

    from forceskills.skills.shipped import INS, compliant_insertion

    assert insert.skill == compliant_insertion(replace(INS, M=0.2, D=15.0))


def test_the_issues_seed_inserts() -> None:
    """Issue 17: at x = 1 mm this seed made the paper's program release the plunger 61 mm deep
    (the lateral admittance rang in the chamfer, the 1 N guard read it as the bottom)."""
    rep = _peg(x_offset_mm=1.0, seed=1817441348)
    assert rep["success"] and rep["metrics"]["inserted"], rep["trace"]
    assert rep["metrics"]["insertion_depth_mm"] >= 79.5


def test_the_papers_lateral_admittance_rings_in_the_chamfer(tmp_path) -> None:
    """The cause of issue 17's failures: the same program with the paper's M = 0.2 kg, D = 15 N s/m
    on x and y (unstable at the entry's 8.75 kN/m, (A.7)) oscillates against the chamfer: lateral
    forces of 10-20 N against 5.6 N with the shipped M = 0.5 kg, D = 150 N s/m."""
    from forceskills.scenarios.assembly_scenarios import EXAMPLES

    text = (EXAMPLES / "plunger_insertion.task").read_text()
    paper = text.replace("M          = 0.5 kg", "M          = 0.2 kg").replace("D          = 150 Ns/m",
                                                                               "D          = 15 Ns/m")
    assert paper != text
    (tmp_path / "paper_admittance.task").write_text(paper)
    rep = _peg(x_offset_mm=1.0, seed=1817441348, program=str(tmp_path / "paper_admittance.task"))
    shipped = _peg(x_offset_mm=1.0, seed=1817441348)
    assert rep["metrics"]["misalignment_force_max_N"] > 10.0
    assert shipped["metrics"]["misalignment_force_max_N"] < 8.0


def test_peg_in_hole_hysteresis_in_the_trace() -> None:
    """Section 6.3: stop at |Fz| >= 1 N (here the chamfer, before the expected depth), resume below 0.5 N."""
    rep = _peg(x_offset_mm=2.0)
    states = _states(rep)
    i = states.index("contact")
    assert "insert" in states[i + 1:] and rep["metrics"]["insertion_resumes"] >= 1
    resume = next(e for e in rep["trace"][i + 1:] if e["state"] == "insert")
    assert "0.5 N" in resume["reason"]
    # and the bottom is told from the chamfer by the depth
    assert states[-3:] == ["stopping", "release", "done"]


def test_a_jam_is_backed_off_and_retried() -> None:
    """A tight bore (0.1 mm of clearance) with x = -2 mm and phi = 3 deg jams before the expected depth:
    the stop holds, the program backs off, retries force-bounded and inserts (measured: 6.6 s). With
    the Stop synced to the robot's velocity (issue 14) x = +2 mm, phi = 3 deg no longer holds the jam:
    the hysteresis resumes six times and it inserts in 2.5 s without a recovery. The jams need the
    detailed contact model: the fast one's octagonal liner wedges less at 0.05-0.1 mm of clearance
    (this case inserts in 2.1 s without a stop, the next one clears on the retry; docs/simulation.md)."""
    rep = _peg(clearance_mm=0.1, x_offset_mm=-2.0, phi_offset_deg=3.0, seed=5, contact_model="detailed")
    m = rep["metrics"]
    states = _states(rep)
    assert "back_off" in states and states[-3:] == ["retry", "release", "done"]
    assert rep["success"] and m["inserted"] and m["insertion_recoveries"] == 1


def test_a_plunger_beside_the_bore_has_no_insertion_time() -> None:
    """x = 9 mm at 150 mm/s: the plunger slides off the body and its tip passes the bottom's depth
    19 mm beside the bore axis. It is not at the bottom: no insertion time and no bottom split (it
    reported 6.84 s, a 0.039 N "impact", the plunger's own weight, and a 6.5 N "press"; found by an
    audit at issue 15's stop 30). The force before is still measured."""
    rep = _peg(x_offset_mm=9.0, speed_mm_s=150.0)
    m = rep["metrics"]
    assert not rep["success"] and not m["inserted"] and m["insertion_lateral_mm"] > 5.0
    assert math.isnan(m["insertion_time_s"])
    assert math.isnan(m["bottom_impact_N"]) and math.isnan(m["bottom_press_max_N"])
    assert math.isnan(m["press_at_release_N"])
    assert m["misalignment_force_max_N"] > 1.0


def test_the_time_above_f_max_is_the_time_spent_above_it() -> None:
    """One 4 ms sample above F_max 3 s into the rotation is 4 ms, not the 3.004 s from the rotation's
    start to it (the metric was that span; found by an audit at issue 15's stop 30)."""
    from types import SimpleNamespace

    from forceskills.scenarios.assembly_scenarios import _cap_metrics

    n = 1500
    t = np.arange(n) * 0.004
    ser = {k: np.zeros(n) for k in ("F_bayonet_N", "Fz_est_N", "Tz_true_Nm")}
    ser["t"] = t
    ser["F_bayonet_N"][:] = 0.4
    ser["F_bayonet_N"][750] = 0.55
    ser["F_bayonet_N"][751] = 0.51
    ser["Fz_est_N"][:] = -0.4
    trace = [{"t": 0.0, "state": "screw"}, {"t": t[-1] + 0.004, "state": "stop_rotation"},
             {"t": t[-1] + 0.01, "state": "release_cap"}]
    out = _cap_metrics(trace, ser, ["screw"] * n, True, SimpleNamespace(world=SimpleNamespace(), ts=0.004), 0.2, 0.5)
    assert out["time_above_f_max_s"] == pytest.approx(0.008)
    assert out["force_max_N"] == pytest.approx(0.55)


def test_a_jam_that_holds_fails_with_the_plunger_in_the_hand() -> None:
    """A jam the retry cannot clear (0.05 mm of clearance, phi = 8 deg) ends the program in 'failed'
    with the plunger still held: it is never released half in."""
    rep = _peg(clearance_mm=0.05, phi_offset_deg=8.0, seed=5, contact_model="detailed")
    states = _states(rep)
    assert rep["metrics"]["final_state"] == "failed" and not rep["success"]
    assert "retry" in states and "release" not in states


_CAP_RUNS: dict[tuple, dict] = {}


def _cap(**kw: float) -> dict:
    """One cap-rotation run per parameter set, shared by the tests below."""
    key = tuple(sorted(kw.items()))
    if key not in _CAP_RUNS:
        _CAP_RUNS[key] = run_scenario("cap-rotation", kw)
    return _CAP_RUNS[key]


def _assert_fastened(rep: dict) -> dict:
    m = rep["metrics"]
    assert rep["success"] and m["fastened"] and m["cap_locked"], rep["trace"]
    assert not m["contact_lost"]
    # the torque guard fires on the *estimated* |tau_z| >= 0.05 N m at the slot end; the
    # true torque has risen to within the estimate's error of it
    stop = next(e for e in rep["trace"] if e["state"] == "stopping")
    assert "Tz" in stop["reason"] and m["peak_torque_Nm"] >= 0.04
    # and the scene agrees: the pins in the legs, near the slots' ends
    assert 25.0 <= m["cap_turn_deg"] <= 31.0
    return m


def _assert_in_band_throughout(m: dict) -> None:
    """Section 7.3's bound on the true (bayonet) force, over the whole rotation."""
    assert 0.2 <= m["force_min_N"] and m["force_max_N"] <= 0.5 and m["time_above_f_max_s"] == 0.0


@pytest.mark.parametrize("stiffness", [1300.0, 1450.0, 1600.0])
def test_cap_rotation_keeps_the_force_in_its_band(stiffness: float) -> None:
    rep = _cap(stiffness_N_m=stiffness)
    assert "0.4 N" in next(e for e in rep["trace"] if e["state"] == "screw")["reason"]
    assert _states(rep) == ["approach", "contact", "screw", "stopping", "release", "done"]  # aligned: no search
    m = _assert_fastened(rep)
    _assert_in_band_throughout(m)
    assert m["cap_tilt_deg"] <= 1.0  # no offsets: the cap sits square on the body


@pytest.mark.parametrize("stiffness", [1300.0, 1600.0])
def test_cap_rotation_with_5deg_offsets(stiffness: float) -> None:
    """Section 7.3: 5 deg on phi and theta of the approach pose, K at both ends of the interval."""
    m = _assert_fastened(_cap(stiffness_N_m=stiffness, phi_offset_deg=5.0, theta_offset_deg=5.0))
    _assert_in_band_throughout(m)
    # the paper's rotational admittance does not level the cap: it latches tilted
    assert m["cap_tilt_deg"] > 2.0


@pytest.mark.parametrize("psi", [-20.0, 20.0])
def test_cap_rotation_finds_the_slots_when_misaligned_in_psi(psi: float) -> None:
    """The bayonet misaligned by 20 deg: the skirt sits on the pins, short of z_engaged. The program
    turns the cap back (then forward), force-bounded, until it drops into the slots' entries, and
    screws it as the paper does, the true force in [0.2, 0.5] N through the whole rotation."""
    rep = _cap(stiffness_N_m=1450.0, phi_offset_deg=5.0, theta_offset_deg=5.0, psi_offset_deg=psi)
    states = _states(rep)
    assert states[:3] == ["approach", "contact", "search_back"] and "engage" in states
    # ahead in the screwing direction: found turning back; behind: not within the 34 deg back, found forward
    assert ("search_forward" in states) is (psi < 0)
    m = _assert_fastened(rep)
    _assert_in_band_throughout(m)


def test_the_papers_switching_force_keeps_the_entry_transient_small() -> None:
    """With the paper's F_z^thr,up = 0.5 N = F_max the rotation starts on the
    bound: the true force can be above F_max for a few tens of ms at the entry
    (0.552 N for 40 ms in this run), in band after it (docs/simulation.md)."""
    rep = _cap(stiffness_N_m=1600.0, phi_offset_deg=5.0, theta_offset_deg=5.0, switch_force_N=0.5)
    assert "0.5 N" in next(e for e in rep["trace"] if e["state"] == "screw")["reason"]
    m = _assert_fastened(rep)
    # the entry transient stays small and short, the rest of the rotation in band
    assert m["force_max_N"] <= 0.6 and m["time_above_f_max_s"] <= 0.1
    assert 0.2 <= m["force_min_N"] and m["force_max_settled_N"] <= 0.5


def test_force_estimate_error_during_the_rotation() -> None:
    """The observer's estimate against the bayonet's true force, pinned."""
    m = _cap(stiffness_N_m=1450.0)["metrics"]
    assert m["screw_force_estimate_rmse_N"] < 0.05
    assert abs(m["screw_force_estimate_bias_N"]) < 0.04


@pytest.mark.parametrize("seed", [0, 1])
def test_pipette_assembles_end_to_end(seed: int) -> None:
    rep = run_scenario("pipette", {"seed": seed})
    m = rep["metrics"]
    assert rep["success"] and m["assembled"] and m["inserted"] and m["fastened"], rep["trace"]
    assert not m["contact_lost"]
    _assert_in_band_throughout(m)
    # which way the bayonet angle was measured is reported: by the camera where
    # rendering works (a look after the grasp used to overwrite it with the
    # scene-state fallback: the cap had left the fixture)
    from forceskills.scenarios.cells import make_pipette_cell

    rendering = make_pipette_cell("bare", {}).camera.available()
    assert rep["look_and_move"] == ("camera" if rendering else "scene_state")


class _PosedCell:
    """The part poses a finished run leaves behind, without the simulation."""

    def __init__(self, turn_deg: float, height_mm: float, tilt_deg: float = 0.0) -> None:
        from types import SimpleNamespace

        from forceskills.sim.pipette_scene import PipetteGeometry

        self.scene = SimpleNamespace(geometry=PipetteGeometry())
        self._turn = turn_deg
        self._cap = pin.SE3(pin.utils.rotate("x", math.radians(tilt_deg)), np.array([0.0, 0.0, height_mm * 1e-3]))

    def cap_angle_deg(self) -> float:
        return self._turn

    def part_pose(self, part: str) -> pin.SE3:
        return pin.SE3.Identity() if part == "body" else self._cap


@pytest.mark.parametrize("turn, height, locked", [
    (29.0, 2.0, True),     # at the slot's end
    (15.0, 2.0, True),     # in the legs: latched, short of the end
    (5.0, 2.0, False),     # still in the vertical entry: it lifts off
    (57.0, 2.0, False),    # past the end: not in the slot it entered (e.g. turned on top of the pins)
    (29.0, 7.6, False),    # right angle, but the skirt rests on the pins
])
def test_fastened_needs_the_pins_in_the_legs(turn: float, height: float, locked: bool) -> None:
    from forceskills.scenarios.assembly_scenarios import _cap_lock

    lock = _cap_lock(_PosedCell(turn, height, tilt_deg=4.0))
    assert lock is not None and lock["cap_locked"] is locked
    assert lock["cap_tilt_deg"] == pytest.approx(4.0)
    assert lock["cap_height_mm"] == pytest.approx(height)


def test_the_largest_slack_weight_solves_every_cycle(tmp_path: Path) -> None:
    """ρ = MAX_SLACK_WEIGHT, in contact on the peg cell, for 0.3 s: no failed cycle. At 1e8 DAQP failed 11 of
    these 75 cycles and at 1e9 69 (docs/controller.md, "Soft bounds"), which the language had allowed."""
    from forceskills.control.commands import MAX_SLACK_WEIGHT

    program = tmp_path / "soft.task"
    program.write_text("state a:\n ForceBounded +z [F_min = 0 N, F_max = 0.3 N, K_min = 1300 N/m, K_max = 1600 N/m, "
                       f"soft = {MAX_SLACK_WEIGHT:g}]\n until time >= 0.3 s\nsuccess done\n")
    rep = run_scenario("peg-in-hole", {"program": str(program)})
    assert rep["controller"]["cycles"] == 75 and rep["controller"]["qp_failures"] == 0, rep["controller"]
