"""The paper's experiments on the simulated YuMi (issue: the pipette in MuJoCo, sections 6-8).

Every run here is a real MuJoCo simulation of the shipped programs with the
wrench estimated by the momentum observer; the true contact forces come from
MuJoCo and are used for the assertions only.
"""

from __future__ import annotations

import math

import pytest

from forceskills.scenarios import run_scenario


def _peg(**kw: float) -> dict:
    return run_scenario("peg-in-hole", kw)


def test_peg_in_hole_nominal() -> None:
    rep = _peg()
    m = rep["metrics"]
    assert rep["success"] and m["inserted"]
    # the paper: about 1.25 s of compliant insertion at 75 mm/s
    assert 1.0 <= m["insertion_time_s"] <= 2.0
    states = [e["state"] for e in rep["trace"]]
    assert states[:3] == ["approach", "insert", "stopping"] and states[-1] == "done"
    assert math.isfinite(m["peak_force_N"]) and m["peak_force_N"] > 1.0
    assert math.isfinite(m["force_estimate_rmse_N"])


@pytest.mark.parametrize("offsets", [{"x_offset_mm": 2.0}, {"x_offset_mm": -2.0}, {"phi_offset_deg": 3.0},
                                     {"phi_offset_deg": -3.0}, {"x_offset_mm": 2.0, "phi_offset_deg": 3.0}],
                         ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()))
def test_peg_in_hole_with_offsets(offsets: dict) -> None:
    rep = _peg(**offsets)
    assert rep["success"] and rep["metrics"]["inserted"], rep["trace"]


def test_peg_in_hole_hysteresis_in_the_trace() -> None:
    """Section 6.3: stop at |Fz| >= 1 N, resume below 0.5 N, stop again."""
    rep = _peg(phi_offset_deg=3.0)
    states = [e["state"] for e in rep["trace"]]
    i = states.index("stopping")
    assert "insert" in states[i + 1:] and rep["metrics"]["insertion_resumes"] >= 1
    resume = next(e for e in rep["trace"][i + 1:] if e["state"] == "insert")
    assert "0.5 N" in resume["reason"]


@pytest.mark.parametrize("stiffness", [1300.0, 1450.0, 1600.0])
def test_cap_rotation_keeps_the_force_in_its_band(stiffness: float) -> None:
    rep = run_scenario("cap-rotation", {"stiffness_N_m": stiffness})
    m = rep["metrics"]
    assert rep["success"] and m["fastened"]
    assert not m["contact_lost"]
    # after the entry transient (the rotation starts at the switching force 0.5 N = F_max)
    assert 0.2 <= m["force_min_settled_N"] and m["force_max_settled_N"] <= 0.5
    assert m["time_above_f_max_s"] <= 0.1
    # the torque guard fires on the *estimated* |tau_z| >= 0.05 N m at the slot end; the
    # true torque has risen to within the estimate's error of it
    stop = next(e for e in rep["trace"] if e["state"] == "stopping")
    assert "Tz" in stop["reason"] and m["peak_torque_Nm"] >= 0.04
    # and the scene agrees: the pins at the slots' ends, the cap level and seated
    assert m["cap_locked"] and abs(m["cap_turn_deg"] - 30.0) <= 3.0 and m["cap_tilt_deg"] <= 2.0


def test_force_estimate_error_during_the_rotation() -> None:
    """The observer's estimate against the bayonet's true force, pinned."""
    m = run_scenario("cap-rotation", {})["metrics"]
    assert m["screw_force_estimate_rmse_N"] < 0.05
    assert abs(m["screw_force_estimate_bias_N"]) < 0.04


@pytest.fixture(scope="module")
def cap_5deg() -> dict:
    return run_scenario("cap-rotation", {"phi_offset_deg": 5.0, "theta_offset_deg": 5.0})


@pytest.mark.xfail(strict=True, reason="known shortfall: with 5 deg phi/theta offsets the tilted skirt jams on "
                   "the body (0.3 mm radial clearance admits about 3 deg over the skirt's engagement) and the "
                   "paper's rotational admittance (D_rot = 50 Nms/rad) cannot level it with mNm contact torques")
def test_cap_rotation_with_5deg_offsets_keeps_contact(cap_5deg: dict) -> None:
    m = cap_5deg["metrics"]
    assert m["fastened"] and not m["contact_lost"]


def test_a_cap_that_missed_its_slots_is_not_fastened(cap_5deg: dict) -> None:
    """The torque guard also fires on a jam: 'fastened' needs the scene to agree
    (the pins at the slots' ends), and the scenario then fails (exit 1)."""
    m = cap_5deg["metrics"]
    assert not m["cap_locked"] and not m["fastened"] and not cap_5deg["success"]
    assert abs(m["cap_turn_deg"] - 30.0) > 3.0 or m["cap_tilt_deg"] > 2.0 or abs(m["cap_height_mm"]) > 2.4


@pytest.mark.parametrize("seed", [0, 1])
def test_pipette_assembles_end_to_end(seed: int) -> None:
    rep = run_scenario("pipette", {"seed": seed})
    m = rep["metrics"]
    assert rep["success"] and m["assembled"] and m["inserted"] and m["fastened"], rep["trace"]
    assert not m["contact_lost"]
    assert rep["look_and_move"]  # which way the bayonet angle was measured is reported
