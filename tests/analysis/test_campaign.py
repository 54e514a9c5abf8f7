"""Robustness campaigns: expansion, validation, local/Ray backends, resume, Ctrl-C, aggregation, plot."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from forceskills.analysis.campaign import DEFAULT_TRIAL_TIMEOUT_S as cp_DEFAULT_TIMEOUT
from forceskills.analysis.campaign import (
    CampaignSpec,
    InlineRunner,
    Progress,
    aggregate,
    parse_campaign,
    run_campaign,
    run_trial,
    wilson_interval,
)
from forceskills.analysis.campaign.table import format_table
from forceskills.cli import main
from forceskills.errors import ConfigError

SHORT = ["--set", "duration_s=0.5"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _volatile_free(t: dict[str, Any]) -> dict[str, Any]:
    """A trial without its timing fields (they differ between two runs of the same trial)."""
    t = json.loads(json.dumps(t))
    t.pop("wall_time_s", None)
    if t.get("controller"):
        t["controller"].pop("cycle_us", None)
    return t


# ------------------------------------------------------------------ expansion
def test_grid_expansion_is_the_cartesian_product_with_trial_seeds() -> None:
    spec = parse_campaign("force-bound", ["stiffness_N_m=1100,1450,1800", "force_noise_N=0,0.02"],
                          trials=3, seed=7, sets=["duration_s=0.5"])
    cells = spec.cells()
    assert len(cells) == 6
    assert cells[0] == {"stiffness_N_m": 1100.0, "force_noise_N": 0.0}
    assert cells[1] == {"stiffness_N_m": 1100.0, "force_noise_N": 0.02}  # row-major, last key fastest
    assert cells[-1] == {"stiffness_N_m": 1800.0, "force_noise_N": 0.02}
    trials = spec.expand()
    assert len(trials) == 18
    assert [(t.cell, t.trial) for t in trials[:4]] == [(0, 0), (0, 1), (0, 2), (1, 0)]
    assert all(t.params["duration_s"] == 0.5 for t in trials)
    # one seed per trial index, the same in every cell (common random numbers), distinct across trials
    seeds = {t.trial: set() for t in trials}
    for t in trials:
        seeds[t.trial].add(t.params["seed"])
    assert all(len(s) == 1 for s in seeds.values())
    assert len({next(iter(s)) for s in seeds.values()}) == 3
    # reproducible from --seed, different for another --seed
    again = parse_campaign("force-bound", ["stiffness_N_m=1100,1450,1800", "force_noise_N=0,0.02"],
                           trials=3, seed=7, sets=["duration_s=0.5"]).expand()
    assert [t.params for t in again] == [t.params for t in trials]
    other = parse_campaign("force-bound", ["stiffness_N_m=1100,1450,1800", "force_noise_N=0,0.02"],
                           trials=3, seed=8, sets=["duration_s=0.5"]).expand()
    assert [t.params["seed"] for t in other] != [t.params["seed"] for t in trials]


def test_seed_key_is_not_overridden_when_fixed_or_absent() -> None:
    fixed = parse_campaign("force-bound", trials=2, sets=["seed=5"]).expand()
    assert [t.params["seed"] for t in fixed] == [5, 5]
    no_seed = parse_campaign("joint-limits", ["task_speed_m_s=1,1.5"], trials=2).expand()
    assert all("seed" not in t.params for t in no_seed) and len(no_seed) == 4


def test_random_sampling_is_uniform_in_range_and_reproducible() -> None:
    spec = parse_campaign("force-bound", ["force_noise_N=0,0.02"], ["stiffness_N_m=1200:1800", "gap_mm=1:3"],
                          trials=40, seed=3)
    trials = spec.expand()
    assert len(trials) == 80
    ks = [t.params["stiffness_N_m"] for t in trials if t.cell == 0]
    assert all(1200.0 <= k <= 1800.0 for k in ks) and len(set(ks)) == 40
    assert min(ks) < 1350 and max(ks) > 1650  # spread over the interval
    # the same draws in every cell, reproducible, and different for another seed
    assert ks == [t.params["stiffness_N_m"] for t in trials if t.cell == 1]
    assert [t.params for t in parse_campaign("force-bound", ["force_noise_N=0,0.02"],
                                             ["stiffness_N_m=1200:1800", "gap_mm=1:3"], trials=40,
                                             seed=3).expand()] == [t.params for t in trials]
    other = parse_campaign("force-bound", ["force_noise_N=0,0.02"], ["stiffness_N_m=1200:1800", "gap_mm=1:3"],
                           trials=40, seed=4).expand()
    assert [t.params["stiffness_N_m"] for t in other] != [t.params["stiffness_N_m"] for t in trials]
    # an integer key is drawn as integers, endpoints included
    ints = parse_campaign("force-bound", random=["seed=0:2"], trials=60).expand()
    assert {t.params["seed"] for t in ints} == {0, 1, 2}


@pytest.mark.parametrize("argv, needle", [
    (["--grid", "stiffnes=1,2"], "valid keys"),
    (["--random", "nope=0:1"], "valid keys"),
    (["--set", "bogus=1"], "valid keys"),
    (["--grid", "stiffness_N_m=abc"], "expected a number"),
    (["--grid", "stiffness_N_m=0.5"], "out of range"),
    (["--random", "stiffness_N_m=1800:1200"], "above"),
    (["--random", "stiffness_N_m=1200"], "lo:hi"),
    (["--grid", "stiffness_N_m=1200", "--set", "stiffness_N_m=1300"], "twice"),
    (["--trials", "0"], "--trials"),
    (["--workers", "0"], "--workers"),
    (["--address", "auto"], "--address"),
    (["--plot-axes", "gap_mm", "--grid", "stiffness_N_m=1,2", "--plot", "x.png"], "not a grid key"),
    (["--trial-timeout", "0"], "--trial-timeout"),
    (["--trial-timeout", "nan"], "--trial-timeout"),
    (["--trial-timeout", "inf"], "--trial-timeout"),
    (["--success-target", "1.5"], "--success-target"),
    (["--grid", "stiffness_N_m=1300,1400", "--plot", "map.jpgx"], "PNG"),
    (["--grid", "stiffness_N_m=1300,1400", "--plot", "/no/such/dir/map.png"], "does not exist"),
    (["--grid", "stiffness_N_m=1300,1400", "--plot", "m" * 300 + ".png"], "File name too long"),
])
def test_bad_input_exits_2_with_one_line(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    rc = main(["campaign", "force-bound", *argv, "--report", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("forceskills: error:") and needle in err
    assert "Traceback" not in err
    assert not (tmp_path / "r.json").exists()


def test_a_report_path_that_is_a_directory_fails_before_the_run(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "force-bound", "--report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a directory" in err and "Traceback" not in err and list(tmp_path.iterdir()) == []


def test_a_report_name_the_system_refuses_fails_before_the_run(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Before, a name too long for the file system was a traceback (OSError out of ``Path.is_dir``)."""
    assert main(["campaign", "force-bound", "--report", str(tmp_path / ("r" * 300 + ".json"))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("forceskills: error: --report: cannot use the path") and "File name too long" in err
    assert err.count("\n") == 1 and list(tmp_path.iterdir()) == []


def test_a_bad_program_fails_before_any_trial(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Before, every trial ran and failed with the same error, and the campaign exited 0."""
    bad = tmp_path / "bad.task"
    bad.write_text("state a:\n    MoveAlong z [10]\n    until time >= 1 s\nsuccess done\n")
    good = Path(__file__).resolve().parents[2] / "examples" / "plunger_insertion.task"
    report = tmp_path / "c.json"
    cases = [
        (["--set", f"program={tmp_path / 'missing.task'}"], "every trial: program: no such file"),
        (["--set", f"program={tmp_path}"], "is not a regular file"),
        (["--grid", f"program={good},{bad}"], f"cell 1 (program={bad}): {bad}:2:18: missing unit"),
    ]
    for args, needle in cases:
        assert main(["campaign", "peg-in-hole", *args, "--workers", "1", "--report", str(report)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("forceskills: error: ") and needle in err and err.count("\n") == 1, err
        assert not report.exists()
    spec = parse_campaign("peg-in-hole", [f"program={good},{bad}"], trials=2)
    with pytest.raises(ConfigError, match="cell 1 .*missing unit"):
        run_campaign(spec, report_path=report)
    assert not report.exists()


def test_an_empty_grid_value_is_refused() -> None:
    with pytest.raises(ConfigError, match="--grid x_offset_mm: an empty value in '1,,2'"):
        parse_campaign("peg-in-hole", ["x_offset_mm=1,,2"])


def test_unknown_key_lists_the_valid_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "force-bound", "--grid", "stiffnes=1"]) == 2
    err = capsys.readouterr().err
    for key in ("stiffness_N_m", "force_noise_N", "seed", "duration_s"):
        assert key in err


def test_unknown_scenario_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "no-such-scenario"]) == 2
    assert "force-bound" in capsys.readouterr().err


# ---------------------------------------------------------------- aggregation
def _trial(cell: int, trial: int, success: bool, metrics: dict[str, Any], **kw: Any) -> dict[str, Any]:
    return {"cell": cell, "trial": trial, "success": success, "metrics": metrics,
            "params": kw.pop("params", {}), "sim_time_s": kw.pop("sim_time_s", 2.0), **kw}


def test_aggregate_is_generic_with_the_named_aggregates() -> None:
    spec = CampaignSpec("x", grid={"program": ["a.task", "b.task"]})
    trials = [
        _trial(0, 0, True, {"inserted": True, "insertion_time_s": 1.0, "peak_force_N": 3.0, "force_max_N": 9.0}),
        _trial(0, 1, False, {"inserted": False, "insertion_time_s": 5.0, "peak_force_N": 7.0, "force_max_N": 9.0}),
        _trial(0, 2, True, {"inserted": True, "insertion_time_s": 2.0, "peak_force_N": 4.0, "force_max_N": 1.0}),
        _trial(1, 0, False, {}, error="RuntimeError: boom"),
        _trial(1, 1, True, {"inserted": True, "insertion_time_s": 4.0, "peak_force_N": 2.0}),
    ]
    agg = aggregate(spec, trials)
    a, b = agg
    assert a["params"] == {"program": "a.task"} and a["n"] == 3 and a["errors"] == 0 and a["failures"] == {}
    assert a["successes"] == 2 and a["success_rate"] == pytest.approx(2 / 3)
    assert a["success_ci95"] == pytest.approx(list(wilson_interval(2, 3)))
    # successful trials only: 1.0 and 2.0 (sample standard deviation, n - 1)
    assert a["time_s"] == {"metric": "insertion_time_s", "n": 2, "mean": 1.5, "std": pytest.approx(0.5 ** 0.5),
                           "min": 1.0, "max": 2.0}
    assert a["peak_force_N"] == {"metric": "peak_force_N", "n": 3, "mean": pytest.approx(14 / 3),
                                 "std": pytest.approx(((3 - 14 / 3) ** 2 + (7 - 14 / 3) ** 2 + (4 - 14 / 3) ** 2)
                                                      ** 0.5 / 2 ** 0.5), "max": 7.0}
    assert a["metrics"]["inserted"] == {"rate": pytest.approx(2 / 3)}
    assert a["metrics"]["peak_force_N"] == {"mean": pytest.approx(14 / 3), "min": 3.0, "max": 7.0}
    assert a["force_bound_violation_N"] == {"mean": None, "max": None}
    assert b["n"] == 2 and b["errors"] == 1 and b["success_rate"] == 0.5
    assert b["failures"] == {"exception": 1}  # a record of format 1 (no "failure" field) raised
    assert b["metrics"]["peak_force_N"] == {"mean": 2.0, "min": 2.0, "max": 2.0}
    assert b["time_s"]["std"] is None and b["time_s"]["n"] == 1  # no spread from one value


def test_a_success_without_the_time_metric_is_left_out_of_the_time(capsys: pytest.CaptureFixture[str]) -> None:
    """Before, such a trial counted with its whole simulated time: the paper's program's cell (x=-1, phi=0) read
    1.30 s over 18 successes, of which 13 had released short of the bottom (no insertion time); the 5 that have
    one average 1.65 s."""
    spec = CampaignSpec("x", grid={"k": [1]})
    trials = [_trial(0, 0, True, {"insertion_time_s": 1.6}, sim_time_s=3.0),
              _trial(0, 1, True, {"insertion_time_s": 1.8}, sim_time_s=3.0),
              _trial(0, 2, True, {"insertion_time_s": None}, sim_time_s=1.1)]
    (a,) = aggregate(spec, trials)
    assert a["time_s"]["metric"] == "insertion_time_s" and a["time_s"]["n"] == 2
    assert a["time_s"]["mean"] == pytest.approx(1.7) and a["time_s"]["min"] == 1.6
    report = {"campaign": {"grid": {"k": [1]}}, "aggregate": [a]}
    row = format_table(report).splitlines()[2]
    assert "1.7 ± 0.14 (2 of 3)" in row


def test_aggregate_force_bound_violation_and_fallbacks() -> None:
    spec = CampaignSpec("x", grid={"k": [1, 2]})
    bound = {"f_min_N": 0.2, "f_max_N": 0.5}
    trials = [
        _trial(0, 0, True, {"force_min_N": 0.25, "force_max_N": 0.45}, params=bound, sim_time_s=2.0),
        _trial(0, 1, False, {"force_min_N": 0.15, "force_max_N": 0.48}, params=bound, sim_time_s=2.0),
        _trial(1, 0, False, {"force_min_N": 0.21, "force_max_N": 0.58}, params=bound, sim_time_s=1.0),
        _trial(1, 1, True, {"force_bound_violation_N": 0.03}, sim_time_s=1.5),
    ]
    a, b = aggregate(spec, trials)
    assert a["time_s"] == {"metric": "sim_time_s", "n": 1, "mean": 2.0, "std": None, "min": 2.0, "max": 2.0}
    assert a["peak_force_N"]["metric"] == "force_max_N" and a["peak_force_N"]["max"] == 0.48
    assert a["force_bound_violation_N"]["max"] == pytest.approx(0.05)
    assert a["force_bound_margin_N"]["min"] == pytest.approx(-0.05)
    assert b["force_bound_violation_N"]["max"] == pytest.approx(0.08)  # 0.58 - 0.5 beats the reported 0.03
    assert b["time_s"]["mean"] == 1.5


# --------------------------------------------------------------- local runs
GRID = ["--grid", "stiffness_N_m=1100,1800", "--grid", "f_min_N=0.2,0.6"]  # f_min 0.6 > f_max 0.5: raises


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A small local campaign with 2 workers through the CLI (8 trials, 4 of them raise in the worker)."""
    path = tmp_path_factory.mktemp("campaign") / "local.json"
    rc = main(["campaign", "force-bound", *GRID, "--trials", "2", *SHORT, "--set", "force_noise_N=0.01",
               "--workers", "2", "--report", str(path), "--save-every", "2"])
    assert rc == 0
    return path, " ".join([*GRID, "--trials", "2", *SHORT, "--set", "force_noise_N=0.01"])


def test_local_campaign_report_matches_its_trials(local_run: tuple[Path, str]) -> None:
    path, _ = local_run
    rep = json.loads(path.read_text())
    assert rep["scenario"] == "force-bound" and rep["interrupted"] is False and rep["complete"] is True
    c = rep["campaign"]
    assert c["grid"] == {"stiffness_N_m": [1100.0, 1800.0], "f_min_N": [0.2, 0.6]}
    assert c["trials"] == 2 and c["backend"] == "local" and c["workers"] == 2
    assert c["started"] and c["finished"]
    trials = rep["trials"]
    assert [(t["cell"], t["trial"]) for t in trials] == [(c, t) for c in range(4) for t in range(2)]
    # the worker-side exception is a failed trial with a one-line error, not a crash
    for t in trials:
        if t["params"]["f_min_N"] == 0.6:
            assert t["success"] is False and "ConfigError" in t["error"] and "f_min < f_max" in t["error"]
            assert "\n" not in t["error"] and "Traceback" not in t["error"]
        else:
            assert "error" not in t and t["success"] is True
            assert t["params"]["duration_s"] == 0.5 and t["metrics"]["force_max_N"] <= 0.5 + 0.03
    # two trials of a cell got different seeds, so different noise
    assert trials[0]["params"]["seed"] != trials[1]["params"]["seed"]
    assert trials[0]["metrics"]["final_force_N"] != trials[1]["metrics"]["final_force_N"]
    # the aggregate is the aggregate of these trials
    assert len(rep["aggregate"]) == 4
    for a in rep["aggregate"]:
        mine = [t for t in trials if t["cell"] == a["cell"]]
        assert a["params"] == {k: mine[0]["params"][k] for k in ("stiffness_N_m", "f_min_N")}
        assert a["n"] == len(mine) == 2
        assert a["success_rate"] == sum(t["success"] for t in mine) / 2
        assert a["errors"] == sum("error" in t for t in mine)
        ok = [t for t in mine if "error" not in t]
        if ok:
            fmax = [t["metrics"]["force_max_N"] for t in ok]
            assert a["peak_force_N"]["max"] == max(fmax)
            assert a["peak_force_N"]["mean"] == pytest.approx(sum(fmax) / len(fmax))
            viol = [max(0.0, t["params"]["f_min_N"] - t["metrics"]["force_min_N"],
                        t["metrics"]["force_max_N"] - t["params"]["f_max_N"]) for t in ok]
            assert a["force_bound_violation_N"]["max"] == pytest.approx(max(viol))
            assert a["metrics"]["contact_lost"] == {"rate": 0.0}
            assert a["metrics"]["force_min_N"]["min"] == min(t["metrics"]["force_min_N"] for t in ok)
            assert a["time_s"]["metric"] == "sim_time_s" and a["time_s"]["n"] == len(ok)
            assert a["time_s"]["mean"] == pytest.approx(0.5) and a["time_s"]["max"] == pytest.approx(0.5)
        else:
            assert a["peak_force_N"]["max"] is None and a["metrics"] == {}


def test_resume_completes_a_truncated_report_keeping_the_old_trials(local_run: tuple[Path, str],
                                                                    tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    full_path, args = local_run
    full = json.loads(full_path.read_text())
    part = json.loads(full_path.read_text())
    # an interruption after half the trials (out of order, as a pool finishes them)
    kept = [part["trials"][i] for i in (0, 3, 5, 6)]
    for t in kept:
        t["marker"] = "from the first run"
    part["trials"], part["interrupted"] = kept, True
    # the first run's code was another commit: the resume keeps it and records its own
    first_software = {**part["campaign"]["software"], "commit": "0" * 40}
    part["campaign"]["software"] = first_software
    path = tmp_path / "part.json"
    path.write_text(json.dumps(part))
    rc = main(["campaign", "force-bound", *args.split(), "--workers", "2", "--resume", str(path)])
    assert rc == 0
    assert "4 run now" in capsys.readouterr().out
    rep = json.loads(path.read_text())  # written back to the --resume file
    assert rep["interrupted"] is False and len(rep["trials"]) == 8 and rep["complete"]
    assert rep["campaign"]["started"] == full["campaign"]["started"] and len(rep["campaign"]["resumed"]) == 1
    assert rep["campaign"]["software"] == first_software
    assert rep["campaign"]["software_resumed"] == [full["campaign"]["software"]]
    by_key = {(t["cell"], t["trial"]): t for t in rep["trials"]}
    for t in kept:  # untouched, byte for byte
        assert by_key[(t["cell"], t["trial"])] == t
    for t in full["trials"]:  # the re-run ones equal the first run's (same seeds, same noise)
        assert _volatile_free({k: v for k, v in by_key[(t["cell"], t["trial"])].items() if k != "marker"}) \
            == _volatile_free(t)
    assert rep["aggregate"] == full["aggregate"]


def test_resume_refuses_another_campaign(local_run: tuple[Path, str], capsys: pytest.CaptureFixture[str]) -> None:
    path, args = local_run
    before = path.read_text()
    assert main(["campaign", "force-bound", *args.split(), "--trials", "3", "--resume", str(path)]) == 2
    assert "different campaign" in capsys.readouterr().err
    assert main(["campaign", "joint-limits", "--resume", str(path)]) == 2
    assert "scenario 'force-bound'" in capsys.readouterr().err
    assert path.read_text() == before
    assert main(["campaign", "force-bound", "--resume", str(path.parent / "missing.json")]) == 2


def test_ctrl_c_in_the_parent_loop_keeps_finished_trials_and_resumes(tmp_path: Path) -> None:
    spec = parse_campaign("force-bound", ["stiffness_N_m=1300,1450,1600"], trials=2, sets=["duration_s=0.1"])
    calls = []

    def interrupting(scenario: str, cell: int, trial: int, params: dict[str, Any]) -> dict[str, Any]:
        calls.append((cell, trial))
        if len(calls) == 4:
            raise KeyboardInterrupt
        return run_trial(scenario, cell, trial, params)

    path = tmp_path / "r.json"
    res = run_campaign(spec, report_path=path, runner=InlineRunner(spec.scenario, interrupting), save_every=100)
    assert res.interrupted and res.ran == 3
    rep = json.loads(path.read_text())
    assert rep["interrupted"] is True and rep["complete"] is False and len(rep["trials"]) == 3
    assert res.report == rep
    again = run_campaign(spec, report_path=path, resume=rep, runner=InlineRunner(spec.scenario))
    assert not again.interrupted and again.ran == 3
    final = json.loads(path.read_text())
    assert final["interrupted"] is False and len(final["trials"]) == 6
    assert final["trials"][:3] == rep["trials"]


def _interrupt_the_cli(path: Path, gaps_s: tuple[float, ...]) -> tuple[int, str]:
    """A force-bound campaign through the CLI, sent SIGINT once it has saved 2 trials, then again after each
    of ``gaps_s``; its exit code and standard error."""
    cmd = [sys.executable, "-m", "forceskills.cli", "campaign", "force-bound",
           "--grid", "stiffness_N_m=1100,1300,1450,1600,1800", "--trials", "12", "--workers", "2",
           "--report", str(path), "--save-every", "1"]
    # a new session: the signal goes to the whole process group, as Ctrl-C in a terminal does
    # and SIGINT at its default: a test runner started in the background (nohup,
    # `cmd &`) inherits SIGINT ignored, and Python then never installs its handler
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and len(json.loads(path.read_text())["trials"]) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign finished before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        for gap in gaps_s:
            time.sleep(gap)
            os.killpg(proc.pid, signal.SIGINT)
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, err


def test_sigint_to_the_cli_writes_the_report_and_exits_130(tmp_path: Path) -> None:
    path = tmp_path / "sigint.json"
    code, err = _interrupt_the_cli(path, ())
    assert code == 130, err
    rep = json.loads(path.read_text())
    assert rep["interrupted"] is True and 2 <= len(rep["trials"]) < 60
    assert "resume with" in err and f"--resume {path}" in err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err


def test_a_second_ctrl_c_while_the_campaign_stops_does_not_lose_the_report(tmp_path: Path) -> None:
    """Two SIGINTs 10 ms apart: before, the second escaped the abort-and-save, the last report on disk was a
    periodic one (``interrupted`` false) and no resume command was printed."""
    path = tmp_path / "twice.json"
    code, err = _interrupt_the_cli(path, (0.01,))
    assert code == 130, err
    rep = json.loads(path.read_text())
    assert rep["interrupted"] is True and 2 <= len(rep["trials"]) < 60
    assert "Traceback" not in err


# ----------------------------------------------------------------------- ray
@pytest.fixture(scope="module")
def ray_local() -> Iterator[Any]:
    """One local Ray instance (2 CPUs) for the Ray tests of this module."""
    ray = pytest.importorskip("ray", reason="ray is not installed (the optional extra forceskills[cluster])")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()


def test_ray_backend_on_a_local_instance(tmp_path: Path, ray_local: Any) -> None:
    spec = parse_campaign("force-bound", ["stiffness_N_m=1100,1800"], trials=2, sets=["duration_s=0.5"])
    res = run_campaign(spec, backend="ray", workers=2, report_path=tmp_path / "ray.json")
    rep = json.loads((tmp_path / "ray.json").read_text())
    assert not res.interrupted and rep["campaign"]["backend"] == "ray"
    assert len(rep["trials"]) == 4 and all(t["success"] and "error" not in t for t in rep["trials"])
    inline = run_campaign(spec, runner=InlineRunner(spec.scenario)).report
    assert [_volatile_free(t) for t in rep["trials"]] == [_volatile_free(t) for t in inline["trials"]]


def ray_hanging_trial(scenario: str, cell: int, trial: int, params: dict[str, Any]) -> dict[str, Any]:
    """Cell 0 trial 0 never returns (and says which process it hangs in)."""
    if (cell, trial) == (0, 0):
        Path(params["_pid_file"]).write_text(str(os.getpid()))
        while True:
            time.sleep(0.05)
    return run_trial(scenario, cell, trial, {k: v for k, v in params.items() if not k.startswith("_")})


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ray_cancels_a_hung_trial_at_its_timeout(tmp_path: Path, ray_local: Any) -> None:
    from forceskills.analysis.campaign import RayPool
    from forceskills.analysis.campaign.spec import TrialSpec

    ray_local.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the Ray workers cannot import tests
    pool = RayPool("force-bound", 2, None, trial_timeout_s=3.0, fn=ray_hanging_trial)
    pid_file = str(tmp_path / "hung.pid")
    specs = [TrialSpec(c, t, {"duration_s": 0.5, "seed": t, "_pid_file": pid_file}) for c in (0, 1) for t in (0, 1)]
    assert pool.capacity == 2  # with a timeout no task waits in Ray's queue while its clock runs
    out: list[dict[str, Any]] = []
    todo = list(specs)
    with _hard_deadline(60.0):
        while todo or pool.inflight():
            while todo and pool.inflight() < pool.capacity:
                pool.submit(todo.pop(0))
            out += pool.collect(0.5)
    pool.close()
    by_key = {(t["cell"], t["trial"]): t for t in out}
    assert len(by_key) == 4
    hung = by_key[(0, 0)]
    assert hung["failure"] == "timeout" and "cancelled" in hung["error"] and 3.0 <= hung["wall_time_s"] < 10.0
    assert all(by_key[k]["success"] for k in by_key if k != (0, 0))
    assert _gone(int(Path(pid_file).read_text()), within_s=10.0)  # Ray killed the worker it hung in


def test_ray_missing_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert main(["campaign", "force-bound", "--backend", "ray"]) == 2
    assert "forceskills[cluster]" in capsys.readouterr().err


# ---------------------------------------------------------------------- plot
def test_plot_writes_a_png_with_one_panel_per_value_of_the_third_key(tmp_path: Path) -> None:
    from forceskills.analysis.campaign.success_map import plot_success_map, success_grid

    spec = parse_campaign("force-bound", ["stiffness_N_m=1100,1800", "force_noise_N=0,0.02", "speed_mm_s=5,10"],
                          sets=["duration_s=0.5"])
    rep = run_campaign(spec, runner=InlineRunner(spec.scenario)).report
    png = tmp_path / "map.png"
    info = plot_success_map(rep, png)
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 5000
    assert (info["x"], info["y"], info["panel"]) == ("stiffness_N_m", "force_noise_N", "speed_mm_s")
    assert info["panels"] == ["speed_mm_s = 5", "speed_mm_s = 10"]
    data = success_grid(rep, "stiffness_N_m", "force_noise_N", "speed_mm_s")
    assert len(data["panels"]) == 2
    for pan in data["panels"]:
        for yi, noise in enumerate(data["ys"]):
            for xi, k in enumerate(data["xs"]):
                cell = [a for a in rep["aggregate"] if a["params"] == {"stiffness_N_m": k, "force_noise_N": noise,
                                                                        "speed_mm_s": pan["value"]}][0]
                assert pan["rate"][yi][xi] == cell["success_rate"]
                assert pan["peak"][yi][xi] == cell["peak_force_N"]["max"]
                assert pan["successes"][yi][xi] == cell["successes"] and pan["n"][yi][xi] == cell["n"]
                assert pan["ci"][yi][xi] == cell["success_ci95"]
    # one trial per cell: no cell shows 98 %, every cell is marked
    assert all(len(m) == 4 for m in info["marked"])


def test_plot_from_the_cli(local_run: tuple[Path, str], tmp_path: Path) -> None:
    path, args = local_run
    png = tmp_path / "cli.png"
    # a finished report: resuming runs nothing and draws the map
    assert main(["campaign", "force-bound", *args.split(), "--resume", str(path),
                 "--report", str(tmp_path / "copy.json"), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG_MAGIC


def test_success_map_marks_the_cells_whose_interval_reaches_below_the_target(tmp_path: Path) -> None:
    from forceskills.analysis.campaign import build_report
    from forceskills.analysis.campaign.success_map import plot_success_map, success_grid

    spec = CampaignSpec("x", grid={"x_offset_mm": [0.0, 1.0], "phi_offset_deg": [0.0]}, trials=200)
    trials = [_trial(c, t, t < wins, {"peak_force_N": 10.0}) for c, wins in enumerate((200, 150))
              for t in range(200)]
    rep = build_report(spec, trials, {}, False)
    data = success_grid(rep, "x_offset_mm", "phi_offset_deg", None, target=0.98)
    assert data["panels"][0]["versus"] == [["above", "below"]]  # 200/200: [98.1 %, 100 %]; 150/200 is below
    info = plot_success_map(rep, tmp_path / "m.png", target=0.98)
    assert info["marked"] == [[(1.0, 0.0)]]
    assert plot_success_map(rep, tmp_path / "m.png", target=0.99)["marked"] == [[(0.0, 0.0), (1.0, 0.0)]]
    assert (tmp_path / "m.png").read_bytes()[:8] == PNG_MAGIC


def test_plot_axes_prefer_offsets_and_program() -> None:
    from forceskills.analysis.campaign.success_map import choose_axes

    assert choose_axes(["stiffness_N_m", "phi_offset_deg", "program", "x_offset_mm"]) == \
        ("x_offset_mm", "phi_offset_deg", "program")
    assert choose_axes(["program", "a", "b"]) == ("a", "b", "program")
    assert choose_axes(["a", "b", "c"]) == ("a", "b", "c")
    assert choose_axes(["a"]) == ("a", None, None)
    assert choose_axes(["a", "b", "c"], "c,a") == ("c", "a", None)


def test_plot_missing_matplotlib_is_a_clear_error(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    rc = main(["campaign", "force-bound", "--grid", "stiffness_N_m=1300,1400", "--plot", str(tmp_path / "p.png")])
    assert rc == 2 and "forceskills[plot]" in capsys.readouterr().err


# ------------------------------------------------------------------ progress
def test_progress_line_counts_and_eta() -> None:
    import io

    buf = io.StringIO()
    # a resumed campaign's 5 kept trials (4 ok, 1 failed) count like the new ones
    kept = [{"success": True}] * 4 + [{"success": False, "error": "x"}]
    bar = Progress(20, kept=kept, stream=buf)
    assert bar.line().startswith("[ 5/20]  25%  ok 4 failed 1") and "ETA --:--" in bar.line()
    for i in range(10):
        bar.update({"success": i % 3 != 0})
    line = bar.line()
    assert line.startswith("[15/20]  75%") and "ok 10 failed 5" in line and "ETA" in line
    assert "timeout" not in line
    assert buf.getvalue().count("\n") >= 2  # a line per 10 % when not on a terminal
    bar.update({"success": False, "error": "timeout: ...", "failure": "timeout"})
    assert "ok 10 failed 6 (1 timeout)" in bar.line()


def test_bench_campaign_reports_trials_per_minute(monkeypatch: pytest.MonkeyPatch) -> None:
    from forceskills.analysis.campaign import throughput

    monkeypatch.setattr(throughput, "BENCH_GRID", {"stiffness_N_m": [1300.0, 1600.0]})
    monkeypatch.setattr(throughput, "BENCH_TRIALS_PER_CELL", 1)
    monkeypatch.setattr(throughput, "BENCH_FIXED", {"duration_s": 0.1})
    out = throughput.bench_campaign(None)["campaign_throughput"]
    assert out["scenario"] == "force-bound" and out["trials"] == 2
    assert out["workers_1"] > 0 and out["workers_2"] > 0
    from forceskills.analysis import bench

    assert any(getattr(f, "__name__", "") == "bench_campaign" for _, f in bench.EXTRA_BENCHES)


# ------------------------------------------------------------- statistics
# Newcombe, "Two-sided confidence intervals for the single proportion: comparison of seven methods",
# Statistics in Medicine 17 (1998), Table I, method 3 (score interval without continuity correction)
NEWCOMBE_WILSON = [((81, 263), (0.2553, 0.3662)), ((15, 148), (0.0624, 0.1605)), ((0, 20), (0.0, 0.1611)),
                   ((1, 29), (0.0061, 0.1718))]


@pytest.mark.parametrize("kn, expected", NEWCOMBE_WILSON)
def test_wilson_interval_matches_published_values(kn: tuple[int, int], expected: tuple[float, float]) -> None:
    lo, hi = wilson_interval(*kn)
    assert lo == pytest.approx(expected[0], abs=5e-5) and hi == pytest.approx(expected[1], abs=5e-5)


def test_wilson_interval_at_the_edges_and_bad_input() -> None:
    assert wilson_interval(20, 20) == (pytest.approx(0.83887, abs=1e-5), 1.0)  # 20/20 does not show 98 %
    assert wilson_interval(0, 1) == (0.0, pytest.approx(0.79346, abs=1e-5))
    for k, n in ((0, 0), (3, 2), (-1, 5)):
        with pytest.raises(ValueError):
            wilson_interval(k, n)


def _score_rejects(k: int, n: int, p: float, z: float = 1.959963984540054) -> bool:
    return abs(k - n * p) > z * (n * p * (1 - p)) ** 0.5


@given(n=st.integers(1, 400), data=st.data())
def test_wilson_interval_is_the_set_the_score_test_keeps(n: int, data: st.DataObject) -> None:
    """The ends are where the score test starts rejecting; inside it keeps p, outside it rejects."""
    k = data.draw(st.integers(0, n))
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    eps = 1e-7
    if lo > eps:
        assert _score_rejects(k, n, lo - eps) and not _score_rejects(k, n, lo + eps)
    if hi < 1 - eps:
        assert _score_rejects(k, n, hi + eps) and not _score_rejects(k, n, hi - eps)
    if k < n:  # one more success moves both ends up
        lo2, hi2 = wilson_interval(k + 1, n)
        assert lo2 > lo and hi2 > hi


def test_table_prints_counts_intervals_and_the_target_verdict() -> None:
    from forceskills.analysis.campaign import build_report, format_table

    spec = CampaignSpec("x", grid={"x_offset_mm": [0.0, 1.0, 2.0]}, trials=20)
    trials = [_trial(c, t, t < wins, {"insertion_time_s": 1.0 + 0.1 * (t % 3), "peak_force_N": 20.0 + c})
              for c, wins in enumerate((20, 15, 19)) for t in range(20)]
    trials[-1] = _trial(2, 19, False, {}, error="timeout: no result after 300 s (trial killed)", failure="timeout")
    rep = build_report(spec, trials, {}, False)
    table = format_table(rep)
    head, _, r0, r1, r2, legend = table.splitlines()
    assert [h.strip() for h in head.strip("|").split("|")] == [
        "x_offset_mm", "n", "ok", "rate", "95% CI", "vs 98%", "time mean ± sd [s]", "time max [s]",
        "peak F mean [N]", "peak F max [N]", "errors"]  # no force-bound columns: no cell has a bound
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in (r0, r1, r2)]
    assert cells[0][1:6] == ["20", "20", "100%", "[83.9%, 100%]", "spans"]
    assert cells[1][1:6] == ["20", "15", "75%", "[53.1%, 88.8%]", "below"]
    assert cells[2][1:6] == ["20", "19", "95%", "[76.4%, 99.1%]", "spans"]
    assert cells[2][-1] == "1 timeout" and cells[0][-1] == "0"
    import statistics

    times = [1.0 + 0.1 * (t % 3) for t in range(20)]
    assert cells[0][6] == f"{statistics.mean(times):.3g} ± {statistics.stdev(times):.2g}" and cells[0][9] == "20"
    assert "Wilson" in legend
    assert format_table(rep, target=0.5).splitlines()[2].split("|")[6].strip() == "above"  # 83.9 % >= 50 %


# -------------------------------------------------------------- strict JSON
def _strict_loads(text: str) -> Any:
    def refuse(name: str) -> None:
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def test_reports_are_strict_json_with_null_for_non_finite(tmp_path: Path) -> None:
    import numpy as np

    from forceskills.analysis.campaign import build_report
    from forceskills.analysis.campaign.jsonio import dumps_strict, write_json_atomic

    spec = CampaignSpec("x", grid={"k": [1, 2]})
    trials = [_trial(0, 0, True, {"peak_force_N": float("nan"), "insertion_time_s": 1.0,
                                  "series": np.array([1.0, np.inf, -np.inf])}),
              _trial(1, 0, False, {"peak_force_N": np.float64("inf"), "ok": np.bool_(False)})]
    path = tmp_path / "r.json"
    write_json_atomic(path, build_report(spec, trials, {"note": Path("/x")}, False))
    rep = _strict_loads(path.read_text())
    assert rep["trials"][0]["metrics"]["peak_force_N"] is None
    assert rep["trials"][0]["metrics"]["series"] == [1.0, None, None]
    assert rep["trials"][1]["metrics"] == {"peak_force_N": None, "ok": False}
    assert rep["aggregate"][0]["peak_force_N"]["max"] is None  # a non-finite peak is not a number
    assert rep["campaign"]["note"] == "/x"
    assert _strict_loads(dumps_strict({"a": float("nan")})) == {"a": None}


def test_a_report_named_gz_is_written_gzipped_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The reader takes a ``.gz`` name as gzip (the reports in docs/campaigns are), so the writer
    must too: before, ``--report r.json.gz`` wrote plain JSON there and ``--resume r.json.gz``
    failed with 'Not a gzipped file'."""
    import gzip

    from forceskills.analysis.campaign.report import load_report
    from forceskills.cli import main

    path = tmp_path / "r.json.gz"
    base = ["campaign", "force-bound", "--set", "duration_s=0.2", "--workers", "1", "--report", str(path)]
    assert main([*base, "--trials", "1"]) == 0
    _strict_loads(gzip.decompress(path.read_bytes()).decode())
    assert len(load_report(path)["trials"]) == 1
    assert main(["campaign", "force-bound", "--set", "duration_s=0.2", "--workers", "1", "--trials", "1",
                 "--resume", str(path)]) == 0  # read back, nothing left to run, written again
    rep = load_report(path)
    assert len(rep["trials"]) == 1 and rep["complete"] and rep["campaign"].get("resumed")
    capsys.readouterr()


def test_a_report_name_that_is_not_json_fails_before_the_run(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """``run --report`` and ``bench --report`` refuse a name that is not ``.json``; so does the
    campaign (before, ``--report r.txt`` wrote JSON into r.txt). A report kept under such a name is
    still read by ``--resume`` and continued under a ``--report`` that is one."""
    from forceskills.analysis.campaign.report import load_report
    from forceskills.cli import main

    base = ["campaign", "force-bound", "--set", "duration_s=0.2", "--workers", "1", "--trials", "1"]
    assert main([*base, "--report", str(tmp_path / "r.txt")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("forceskills: error: --report:") and "FILE.json or FILE.json.gz" in err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []

    good = tmp_path / "r.json"
    assert main([*base, "--report", str(good)]) == 0
    old = tmp_path / "old.txt"
    old.write_bytes(good.read_bytes())
    good.unlink()
    capsys.readouterr()
    assert main([*base, "--resume", str(old)]) == 2  # the report would default to old.txt
    err = capsys.readouterr().err
    assert "(the --resume file; give --report FILE.json" in err and err.count("\n") == 1
    assert main([*base, "--resume", str(old), "--report", str(good)]) == 0
    assert load_report(good)["campaign"].get("resumed") and load_report(good)["complete"]
    capsys.readouterr()


def test_a_gz_suffix_in_capitals_is_gzipped_too(tmp_path: Path) -> None:
    import gzip

    from forceskills.analysis.campaign.jsonio import write_json_atomic
    from forceskills.analysis.campaign.paths import check_report_path

    path = tmp_path / "R.JSON.GZ"
    check_report_path(path)
    write_json_atomic(path, {"a": 1})
    assert _strict_loads(gzip.decompress(path.read_bytes()).decode()) == {"a": 1}


def test_the_cli_report_is_strict_json(local_run: tuple[Path, str]) -> None:
    path, _ = local_run
    rep = _strict_loads(path.read_text())
    assert rep["format"] == 2 and rep["statistics"]["success_interval"] == "wilson"
    assert rep["campaign"]["trial_timeout_s"] == cp_DEFAULT_TIMEOUT


# -------------------------------------------------------------------- seeds
def test_trial_seeds_are_pinned_and_derived_from_seed_and_trial() -> None:
    # the values of format 1: a campaign re-run with this version draws the same noise
    assert [t.params["seed"] for t in parse_campaign("force-bound", trials=3, seed=7).expand()] == \
        [2083679832, 369571992, 1009178997]
    assert [t.params["seed"] for t in parse_campaign("force-bound", trials=2, seed=0).expand()] == \
        [821328062, 1817441348]


def test_per_cell_seeding_is_deterministic_distinct_and_stable_when_the_grid_grows() -> None:
    spec = parse_campaign("force-bound", ["stiffness_N_m=1300,1600", "force_noise_N=0.01,0.02"],
                          ["gap_mm=1:3"], trials=4, seed=5, seeding="per-cell")
    trials = spec.expand()
    seeds = [(t.cell, t.trial, t.params["seed"], t.params["gap_mm"]) for t in trials]
    assert len({s[2] for s in seeds}) == 16 and len({s[3] for s in seeds}) == 16  # independent per cell
    assert [t.params for t in parse_campaign("force-bound", ["stiffness_N_m=1300,1600", "force_noise_N=0.01,0.02"],
                                             ["gap_mm=1:3"], trials=4, seed=5, seeding="per-cell").expand()] \
        == [t.params for t in trials]
    grown = parse_campaign("force-bound", ["stiffness_N_m=1300,1450,1600", "force_noise_N=0.01,0.02"],
                           ["gap_mm=1:3"], trials=4, seed=5, seeding="per-cell").expand()
    by_params = {(t.params["stiffness_N_m"], t.params["force_noise_N"], t.trial): t.params for t in grown}
    for t in trials:  # same cell, same trial -> same draws, although the cell's index changed
        assert by_params[(t.params["stiffness_N_m"], t.params["force_noise_N"], t.trial)] == t.params
    common = parse_campaign("force-bound", ["stiffness_N_m=1300,1600"], trials=4, seed=5).expand()
    assert common[0].params["seed"] == common[4].params["seed"]  # common random numbers by default


def test_resume_gives_the_seeds_of_a_single_run(tmp_path: Path) -> None:
    spec = parse_campaign("force-bound", ["stiffness_N_m=1300,1600"], trials=3, seed=11, sets=["duration_s=0.1"],
                          seeding="per-cell")
    single = run_campaign(spec, runner=InlineRunner(spec.scenario)).report
    part = json.loads(json.dumps(single))
    part["trials"] = [part["trials"][i] for i in (1, 4)]
    path = tmp_path / "part.json"
    path.write_text(json.dumps(part))
    from forceskills.analysis.campaign.spec import spec_from_report

    again = spec_from_report(part)
    assert again.seeding.value == "per-cell" and [t.params for t in again.expand()] == \
        [t.params for t in spec.expand()]
    resumed = run_campaign(again, runner=InlineRunner(spec.scenario), resume=part, report_path=path).report
    assert [t["params"] for t in resumed["trials"]] == [t["params"] for t in single["trials"]]
    # the seeding mode is part of the definition: a common-seed resume of it is refused
    with pytest.raises(ConfigError, match="seeding"):
        run_campaign(parse_campaign("force-bound", ["stiffness_N_m=1300,1600"], trials=3, seed=11,
                                    sets=["duration_s=0.1"]), runner=InlineRunner(spec.scenario), resume=part)


def test_resume_command_repeats_the_options_that_matter() -> None:
    from forceskills.analysis.campaign import resume_command

    spec = parse_campaign("force-bound", ["stiffness_N_m=1300,1600"], trials=3, seed=11, seeding="per-cell")
    cmd = resume_command(spec, "/tmp/r.json", "local", 2, None, 12.5)
    assert "--seeds per-cell" in cmd and "--trial-timeout 12.5" in cmd and "--resume /tmp/r.json" in cmd
    assert "--trial-timeout" not in resume_command(parse_campaign("force-bound"), "r.json", "local", None, None)


# ----------------------------------------------------------------- timeouts
# Trial functions the worker processes import from this module (by reference): they misbehave on
# purpose, as a scenario that never returns or a program blocked on a FIFO would.
CHAOS_DIR = "FORCESKILLS_TEST_CHAOS_DIR"


def chaos_trial(scenario: str, cell: int, trial: int, params: dict[str, Any]) -> dict[str, Any]:
    """Cell 0: trial 0 blocks reading a FIFO nobody writes; trial 1 starts a child process and never returns."""
    d = Path(os.environ[CHAOS_DIR])
    if (cell, trial) == (0, 0):
        (d / "fifo-reader.pid").write_text(str(os.getpid()))
        with open(d / "fifo") as f:  # blocks in open(2): no writer, ever
            f.read()
    if (cell, trial) == (0, 1):
        child = subprocess.Popen(["sleep", "600"])
        (d / "grandchild.pid").write_text(str(child.pid))
        while True:
            time.sleep(0.05)
    return run_trial(scenario, cell, trial, params)


def dying_trial(scenario: str, cell: int, trial: int, params: dict[str, Any]) -> dict[str, Any]:
    """Cell 0 trial 0 kills its worker (as a crash in native code would)."""
    if (cell, trial) == (0, 0):
        os._exit(9)
    return run_trial(scenario, cell, trial, params)


@contextlib.contextmanager
def _hard_deadline(seconds: float) -> Iterator[None]:
    """Fail (not hang) if the block takes longer: a regression of the timeout must not hang the suite."""
    def expire(signum: int, frame: Any) -> None:
        raise TimeoutError(f"the campaign did not finish within {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def _gone(pid: int, within_s: float = 5.0) -> bool:
    """The process has exited (and is not a zombie waiting for its parent)."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_hung_trial_is_killed_recorded_as_timeout_and_the_campaign_goes_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from forceskills.analysis.campaign import LocalPool

    os.mkfifo(tmp_path / "fifo")
    monkeypatch.setenv(CHAOS_DIR, str(tmp_path))
    spec = parse_campaign("force-bound", ["stiffness_N_m=1300,1600"], trials=3, sets=["duration_s=0.5"])
    pool = LocalPool(spec.scenario, 2, trial_timeout_s=3.0, fn=chaos_trial)
    t0 = time.monotonic()
    with _hard_deadline(60.0):
        res = run_campaign(spec, runner=pool, report_path=tmp_path / "r.json", save_every=1)
    wall = time.monotonic() - t0
    rep = _strict_loads((tmp_path / "r.json").read_text())
    by_key = {(t["cell"], t["trial"]): t for t in rep["trials"]}
    assert len(by_key) == 6 and rep["complete"] and not res.interrupted
    for key in ((0, 0), (0, 1)):
        t = by_key[key]
        assert t["success"] is False and t["failure"] == "timeout" and t["error"].startswith("timeout")
        assert 3.0 <= t["wall_time_s"] < 10.0
    assert all(by_key[k]["success"] and "error" not in by_key[k] for k in by_key if k not in ((0, 0), (0, 1)))
    assert rep["aggregate"][0]["failures"] == {"timeout": 2} and rep["aggregate"][0]["successes"] == 1
    assert rep["aggregate"][1]["failures"] == {} and rep["aggregate"][1]["successes"] == 3
    assert rep["campaign"]["trial_timeout_s"] == 3.0
    # both hung workers were replaced; nothing is left running: no worker, no child a trial started
    assert len(pool.spawned_pids) >= 3
    assert all(_gone(pid) for pid in pool.spawned_pids)
    assert _gone(int((tmp_path / "grandchild.pid").read_text()))
    assert int((tmp_path / "fifo-reader.pid").read_text()) in pool.spawned_pids
    assert wall < 40.0  # the two hangs cost about one timeout each, in parallel with the other trials


def test_a_trial_that_kills_its_worker_is_retried_once_then_recorded(tmp_path: Path) -> None:
    from forceskills.analysis.campaign import LocalPool

    spec = parse_campaign("force-bound", ["stiffness_N_m=1300,1600"], trials=2, sets=["duration_s=0.5"])
    pool = LocalPool(spec.scenario, 2, trial_timeout_s=30.0, fn=dying_trial)
    with _hard_deadline(60.0):
        rep = run_campaign(spec, runner=pool).report
    t = rep["trials"][0]
    assert (t["cell"], t["trial"]) == (0, 0) and t["failure"] == "worker_died" and "exit code 9" in t["error"]
    assert all(t["success"] for t in rep["trials"][1:]) and len(rep["trials"]) == 4
    assert all(_gone(pid) for pid in pool.spawned_pids)


def test_workers_that_cannot_start_stop_the_campaign_with_one_error() -> None:
    from forceskills.analysis.campaign import CampaignError, LocalPool

    spec = parse_campaign("force-bound", trials=2, sets=["duration_s=0.5"])
    pool = LocalPool("no-such-scenario", 2, trial_timeout_s=30.0)  # get_scenario raises in every worker
    with pytest.raises(CampaignError, match="start-up"):
        run_campaign(spec, runner=pool)
    assert all(_gone(pid) for pid in pool.spawned_pids)


ORPHAN_SCRIPT = """
import sys
import test_campaign
from forceskills.analysis.campaign import LocalPool, parse_campaign, run_campaign
spec = parse_campaign("force-bound", trials=1)
run_campaign(spec, runner=LocalPool("force-bound", 1, trial_timeout_s=600.0, fn=test_campaign.chaos_trial))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG and /proc are Linux's")
def test_a_worker_dies_with_a_campaign_process_that_is_killed(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "fifo")
    env = {**os.environ, CHAOS_DIR: str(tmp_path),
           "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-c", ORPHAN_SCRIPT], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    pid_file = tmp_path / "fifo-reader.pid"
    try:
        deadline = time.monotonic() + 60
        while not pid_file.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pid_file.exists(), proc.stderr.read() if proc.poll() is not None else "no trial started in 60 s"
        worker = int(pid_file.read_text())
        proc.kill()  # no chance to clean up: only the kernel can stop the worker now
        proc.wait(10)
        assert _gone(worker, within_s=5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


@pytest.mark.parametrize("argv, why", [
    (["--set", "seed=3"], "seed is set by --set"),
    (["--grid", "seed=3,4"], "seed is a --grid key"),
])
def test_trials_that_are_repeats_are_noted(argv: list[str], why: str, capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    """The trials of a cell differ only by the seed a campaign derives: with the seed fixed they repeat."""
    rc = main(["campaign", "force-bound", *argv, "--set", "duration_s=0.1", "--trials", "2", "--workers", "1",
               "--report", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert rc == 0 and f"note: {why}: the 2 trials of a cell are repeats" in err


def test_derived_seeds_are_not_noted(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc = main(["campaign", "force-bound", "--set", "duration_s=0.1", "--trials", "2", "--workers", "1",
               "--report", str(tmp_path / "r.json")])
    assert rc == 0 and "repeats" not in capsys.readouterr().err
