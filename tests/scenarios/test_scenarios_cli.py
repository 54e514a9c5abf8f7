"""`forceskills run` / `forceskills scenarios`: exit codes, reports, logs, plots."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from forceskills.cli import main


def test_scenarios_lists_keys_units_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for needle in ("force-bound", "joint-limits", "admittance-1dof", "speed_mm_s=5.0 mm/s", "stiffness_N_m=1450.0 N/m"):
        assert needle in out


def test_run_writes_report_log_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rep, log, png = tmp_path / "r.json", tmp_path / "r.npz", tmp_path / "r.png"
    code = main(["run", "force-bound", "--set", "duration_s=0.8", "--report", str(rep), "--log", str(log),
                 "--plot", str(png)])
    assert code == 0
    report = json.loads(rep.read_text())
    assert report["scenario"] == "force-bound" and report["success"] is True
    assert report["params"]["duration_s"] == 0.8
    data = np.load(log)
    assert {"t", "force_true_N", "trace"} <= set(data.files)
    assert len(data["t"]) == report["controller"]["cycles"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "PASS" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "force-bound", "--set", "nope=1"], "valid keys"),
        (["run", "force-bound", "--set", "speed_mm_s=fast"], "expected a number in mm/s"),
        (["run", "force-bound", "--set", "speed_mm_s=-3"], "out of range"),
        (["run", "force-bound", "--set", "f_min_N=0.6"], "f_min < f_max"),
        (["run", "force-bound", "--set", "speed_mm_s"], "KEY=VALUE"),
        (["run", "force-bound", "--set", "duration_s=1", "--set", "duration_s=2"], "--set duration_s given twice"),
        # refused before the run (before: after a PASS, with exit 2, or a traceback and exit 1)
        (["run", "joint-limits", "--set", "duration_s=0.1", "--plot", "jl.png"], "records no time series"),
        (["run", "force-bound", "--plot", "x.pgf"], "'.pgf' is not a known extension"),
        # in range, and no cycle: a traceback (admittance-1dof) or an empty PASS (joint-limits)
        (["run", "admittance-1dof", "--set", "duration_s=0.01", "--set", "ts=0.02"], "no cycle would run"),
        (["run", "joint-limits", "--set", "duration_s=0.01", "--set", "ts=0.02"], "no cycle would run"),
        (["run", "no-such-scenario"], "no scenario"),
        (["run", "force-bound", "--video", "x.mp4"], "no renderer"),
        (["run", "force-bound", "--report", "/no/such/dir/r.json"], "does not exist"),
    ],
)
def test_bad_input_exits_2_without_traceback(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_failed_run_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    # a damping below K*Ts/2 makes the 1-DoF admittance loop unstable: the scenario fails
    assert main(["run", "admittance-1dof", "--set", "damping=2.0", "--set", "mass=0.05"]) == 1


@pytest.mark.mujoco
def test_snapshots_need_a_renderer_and_are_reported(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from forceskills.errors import ConfigError
    from forceskills.scenarios.registry import RunOptions, run_scenario

    with pytest.raises(ConfigError, match="no renderer"):
        run_scenario("force-bound", {}, RunOptions(snapshots=((0.1, str(tmp_path / "x.png")),)))
    rep = run_scenario("peg-in-hole", {"max_time_s": 0.2}, RunOptions(snapshots=((0.1, str(tmp_path / "s.png")),)))
    (msg,) = rep["snapshots"]  # written, or a plain reason where GL is missing
    assert (tmp_path / "s.png").is_file() == ("not written" not in msg)
    assert rep["cell_timing"]["physics_steps"] == 4 * rep["controller"]["cycles"]
    # MuJoCo's timers of a step's stages: nested, so the parts fit inside the whole
    st = rep["cell_timing"]["physics_us_per_step"]
    assert all(v > 0.0 for v in st.values())
    assert st["broad_phase"] + st["narrow_phase"] <= st["collision"] <= st["position"] < st["step"]
    assert st["kinematics"] + st["inertia"] + st["collision"] + st["constraint_rows"] <= st["position"]
    # the forward pass's stages fit inside the step; the integrator's timer does not add up with them (measured:
    # the five summed exceed the step by about 1 µs in 40), so it is checked on its own
    assert st["position"] + st["velocity"] + st["actuation"] + st["constraint_solver"] <= st["step"]
    assert 0.0 < st["integrator"] < st["step"]
    assert st["step"] == pytest.approx(1e6 * rep["cell_timing"]["physics_s"] / rep["cell_timing"]["physics_steps"])


def test_the_log_is_written_under_the_name_given(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Before, numpy added '.npz' to 'UP.NPZ' (the check accepts the extension in any case): UP.NPZ.npz."""
    log = tmp_path / "UP.NPZ"
    assert main(["run", "force-bound", "--set", "duration_s=0.8", "--log", str(log)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["UP.NPZ"]
    assert {"t", "trace"} <= set(np.load(log).files)
    assert f"time series written to {log}" in capsys.readouterr().out


def test_a_campaign_of_runs_without_a_cycle_is_refused_before_the_first(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "admittance-1dof", "--set", "ts=0.02", "--grid", "duration_s=0.01,1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("forceskills: error: cell 0 (duration_s=0.01): duration_s 0.01 s is shorter")
