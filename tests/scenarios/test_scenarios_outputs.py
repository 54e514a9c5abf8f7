"""`forceskills run` checks every output option before the run (one line, exit 2, under 2 s,
no simulation), and writes strict JSON reports (issue 16, "Inputs" and "Must show").
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forceskills.cli import main
from forceskills.errors import ConfigError
from forceskills.scenarios import outputs, registry
from forceskills.scenarios.registry import Scenario, ScenarioOutcome, report_json


@pytest.fixture
def no_run(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Records (and refuses) any run: a check that fails must fail before the simulation."""
    calls: list[str] = []

    def refuse(name: str, *a: Any, **k: Any) -> dict[str, Any]:
        calls.append(name)
        raise AssertionError("the run started")

    monkeypatch.setattr(registry, "run_scenario", refuse)
    return calls


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str], no_run: list[str]) -> str:
    t0 = time.perf_counter()
    code = main(argv)
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("forceskills: error: "), err
    assert "Traceback" not in err and not no_run
    assert elapsed < 2.0, f"{elapsed:.2f} s"
    return lines[0]


def test_unknown_plot_extension(tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: list[str]) -> None:
    line = _refused(["run", "peg-in-hole", "--plot", str(tmp_path / "x.jpgx")], capsys, no_run)
    assert "--plot: '.jpgx' is not a known extension" in line and ".png" in line and ".pdf" in line


@pytest.mark.parametrize(("flag", "name", "needle"), [
    ("--report", "d/", "is a directory, not a file"),
    ("--report", "d", "is a directory, not a file"),
    ("--report", "r.txt", "--report: '.txt' is not a known extension for this output; use one of .json"),
    ("--log", "series", "--log: no extension is not a known extension for this output; use one of .npz"),
    ("--log", "no/such/dir/s.npz", "does not exist"),
    ("--video", "v.gif", "--video: '.gif' is not a known extension"),
])
def test_bad_output_paths(flag: str, name: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                          no_run: list[str]) -> None:
    (tmp_path / "d").mkdir()
    arg = str(tmp_path / name) + ("/" if name.endswith("/") else "")
    assert needle in _refused(["run", "peg-in-hole", flag, arg], capsys, no_run)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes everywhere")
def test_unwritable_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str], no_run: list[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    try:
        assert "cannot write in" in _refused(["run", "peg-in-hole", "--report", str(ro / "r.json")], capsys, no_run)
    finally:
        ro.chmod(0o700)


def test_video_needs_a_renderer_and_the_extra(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              no_run: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    assert "has no renderer" in _refused(["run", "force-bound", "--video", str(tmp_path / "v.mp4")], capsys, no_run)
    monkeypatch.setattr(outputs, "_have", lambda module: module not in ("imageio", "imageio_ffmpeg"))
    line = _refused(["run", "peg-in-hole", "--video", str(tmp_path / "v.mp4")], capsys, no_run)
    assert "--video needs imageio and imageio-ffmpeg: pip install 'forceskills[video]'" in line


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the MUJOCO_GL backends of Linux")
@pytest.mark.parametrize(("env", "needle"), [
    ({"MUJOCO_GL": "vulkan"}, "MUJOCO_GL=vulkan is not a MuJoCo rendering backend"),
    ({"MUJOCO_GL": None, "DISPLAY": None, "WAYLAND_DISPLAY": None}, "no display for GLFW (MUJOCO_GL is unset"),
    ({"MUJOCO_GL": "glfw", "DISPLAY": None, "WAYLAND_DISPLAY": None}, "no display for GLFW (MUJOCO_GL=glfw"),
])
def test_video_needs_a_usable_mujoco_gl(env: dict[str, str | None], needle: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str], no_run: list[str],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(outputs, "check_video_extras", lambda: None)
    for k, v in env.items():
        if v is None:
            monkeypatch.delenv(k, raising=False)
        else:
            monkeypatch.setenv(k, v)
    assert needle in _refused(["run", "peg-in-hole", "--video", str(tmp_path / "v.mp4")], capsys, no_run)


def test_a_failing_probe_reports_the_childs_last_line() -> None:
    with pytest.raises(ConfigError, match=r"^--video: probe: no GL here$"):
        outputs._probe("import sys\nprint('noise', file=sys.stderr)\nsys.exit('no GL here')", "--video: probe")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11 displays")
def test_viewer_needs_a_usable_display(capsys: pytest.CaptureFixture[str], no_run: list[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert "--viewer needs a display (DISPLAY is not set)" in _refused(["run", "peg-in-hole", "--viewer"], capsys,
                                                                       no_run)
    monkeypatch.setenv("DISPLAY", ":987654")  # set, but no X server behind it: the window probe fails
    assert "--viewer: no usable display" in _refused(["run", "peg-in-hole", "--viewer"], capsys, no_run)


def test_refusal_in_a_fresh_process_is_fast_and_runs_nothing(tmp_path: Path) -> None:
    code = "import sys; from forceskills.cli import main; sys.exit(main(sys.argv[1:]))"
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, "run", "peg-in-hole", "--plot", str(tmp_path / "x.jpgx")],
                          capture_output=True, text=True, timeout=60)
    wall = time.perf_counter() - t0
    assert done.returncode == 2 and done.stdout == ""  # no summary: nothing ran
    assert len(done.stderr.strip().splitlines()) == 1 and "--plot: '.jpgx'" in done.stderr
    assert wall < 5.0, f"{wall:.2f} s (interpreter start included)"


# ------------------------------------------------------------ strict JSON
def test_report_json_writes_non_finite_numbers_as_null() -> None:
    report = {"a": math.nan, "b": [np.float64(np.inf), 1.5, -math.inf], "c": np.int64(3), "d": np.array([1.0, np.nan]),
              "e": (np.bool_(True), np.float32(2.5)), 7: {"f": None, "g": "text"}}
    text = report_json(report)
    assert "NaN" not in text and "Infinity" not in text

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    assert json.loads(text, parse_constant=refuse) == {
        "a": None, "b": [None, 1.5, None], "c": 3, "d": [1.0, None], "e": [True, 2.5], "7": {"f": None, "g": "text"}}


def test_run_report_is_strict_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    def run(params: dict[str, Any], options: registry.RunOptions) -> ScenarioOutcome:
        return ScenarioOutcome(success=True, metrics={"peak_force_N": math.nan, "ratio": math.inf, "ok": 1.0},
                               trace=[{"t": 0.0, "state": "a", "reason": "start"}], cycle_times_s=[1e-4, 2e-4],
                               sim_time_s=0.1, series={"t": np.array([0.0, 0.1]), "x": np.array([np.nan, 1.0])})

    registry._load_all()
    monkeypatch.setitem(registry.SCENARIOS, "nan-metrics", Scenario("nan-metrics", "a report with NaN", (), run))
    rep, log = tmp_path / "r.json", tmp_path / "r.npz"
    assert main(["run", "nan-metrics", "--report", str(rep), "--log", str(log)]) == 0
    capsys.readouterr()

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    data = json.loads(rep.read_text(), parse_constant=refuse)
    assert data["metrics"] == {"peak_force_N": None, "ratio": None, "ok": 1.0}
    assert json.loads(str(np.load(log)["trace"]), parse_constant=refuse)[0]["state"] == "a"


@given(st.text(min_size=1, max_size=300), st.sampled_from([".json", ".npz", ".mp4", "", ".JSON", "/"]))
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_output_path_is_accepted_or_refused_in_one_line(tmp_path: Path, name: str, ext: str) -> None:
    path = str(tmp_path / "out") + "/" + name + ext
    (tmp_path / "out").mkdir(exist_ok=True)
    try:
        got = outputs.check_path("--report", path, (".json",))
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("--report: ")
    else:
        assert got.suffix.lower() == ".json" and got.parent.is_dir() and not got.is_dir()


@pytest.mark.parametrize("n", [3, 10, 11, 20])
def test_every_state_of_a_run_plot_has_its_own_colour(n: int) -> None:
    """tab10 alone repeated its colours from the 11th state on (a program of 12 states had two pairs alike)."""
    pytest.importorskip("matplotlib")
    from forceskills.analysis.plots import state_colours

    colours = state_colours([f"s{i}" for i in range(n)])
    assert len(colours) == n and len(set(colours.values())) == n
