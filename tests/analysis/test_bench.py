"""`forceskills bench`'s pipette real-time factor and its per-cycle split (behaviour, not speed)."""

from __future__ import annotations

import argparse

import pytest

import forceskills.scenarios as scenarios
from forceskills.analysis.bench import bench_pipette


@pytest.mark.mujoco
def test_pipette_bench_splits_the_cycle_into_physics_cell_and_the_rest(monkeypatch: pytest.MonkeyPatch) -> None:
    real = scenarios.run_scenario

    def short(name: str, params: dict) -> dict:  # the first 0.4 s of the main job
        return real(name, {**params, "max_time_s": 0.4})

    monkeypatch.setattr(scenarios, "run_scenario", short)
    out = bench_pipette(argparse.Namespace(pipette_runs=2))["pipette"]
    assert out["cycles"] == 100 and out["sim_time_s"] == pytest.approx(0.4)
    assert len(out["real_time_factor_runs"]) == 2 and out["real_time_factor"] in out["real_time_factor_runs"]
    b = out["breakdown_us_per_cycle"]
    assert min(b["physics_mj_step"], b["cell_python"], b["controller_executor_recorder"]) > 0.0
    assert b["physics_mj_step"] + b["cell_python"] + b["controller_executor_recorder"] == pytest.approx(b["total"])
    assert out["physics_steps"] == 4 * out["cycles"]  # 1 kHz physics under a 250 Hz controller
    assert out["real_time_factor_bound_by_physics"] > out["real_time_factor"]
    # the split is over the control loop: the scene's set-up and the report are apart, and the loop's
    # own factor is higher than the whole run's
    assert out["setup_and_report_s"] > 0.0
    assert b["total"] * out["cycles"] * 1e-6 + out["setup_and_report_s"] == pytest.approx(out["wall_time_s"])
    assert out["real_time_factor_loop"] > out["real_time_factor"]
    assert out["target_real_time_factor"] == 10.0
    assert out["involuntary_switches"] >= 0 and not out["host_steal_ms"] < 0.0  # what took the CPU (nan: none)
    # MuJoCo's stages of a step, in µs per step: its step timer is the split's physics over the steps
    st = out["physics_us_per_step"]
    assert st["step"] * out["physics_steps"] == pytest.approx(b["physics_mj_step"] * out["cycles"])
    assert 0.0 < st["narrow_phase"] <= st["collision"] < st["step"] and 0.0 < st["constraint_solver"] < st["step"]


def test_the_cycle_benchmarks_run_interleaved_in_rounds() -> None:
    """Each benchmark warms up, then the benchmarks alternate chunk by chunk: every one gets n timed
    cycles, in the same rounds (a burst of load falls on all alike)."""
    from forceskills.analysis.bench import _CycleBench, run_interleaved

    order: list[tuple[str, int]] = []

    def make(name: str) -> _CycleBench:
        def cycle(k: int) -> float:
            order.append((name, k))
            return 1e-6 * (k + 1)
        return _CycleBench(cycle, warmup=3)

    a, b = make("a"), make("b")
    run_interleaved([a, b], 23, rounds=5)
    assert order[:6] == [("a", 0), ("a", 1), ("a", 2), ("b", 0), ("b", 1), ("b", 2)]  # the warm-ups
    timed = [name for name, _ in order[6:]]
    # 23 cycles in 5 rounds: chunks of 5, 5, 5, 4, 4, alternating a, b
    expect = sum(([n] * c for c in (5, 5, 5, 4, 4) for n in ("a", "b")), [])
    assert timed == expect
    assert len(a.times) == len(b.times) == 23 and a.times[0] == pytest.approx(4e-6)  # k = 3: after the warm-up
    st = a.stats()["cycle_us"]
    assert st["p5"] <= st["median"] <= st["max"]


def test_run_bench_reports_the_ratios_on_medians_and_on_5th_percentiles() -> None:
    """With mink (the ``bench`` extra): both ratios on both statistics; without it (CI's ``test``
    extra): the cycle figures, mink's entry saying why it is missing, and no ratio."""
    import importlib.util

    from forceskills.analysis.bench import run_bench

    rep = run_bench(100)
    for arm in ("single_arm", "dual_arm"):
        assert rep[arm]["cycles"] == 100 and rep[arm]["qp_failures"] == 0
    if importlib.util.find_spec("mink") is None:
        assert "skipped" in rep["mink_single_arm"] and not [k for k in rep if k.startswith("ratio_")]
        return
    for arm in ("single_arm", "dual_arm"):
        for stat, suffix in (("median", ""), ("p5", "_p5")):
            assert rep[f"ratio_{arm}_to_mink{suffix}"] == pytest.approx(
                rep[arm]["cycle_us"][stat] / rep["mink_single_arm"]["cycle_us"][stat])


@pytest.mark.parametrize("argv, message", [
    (["--report", "/nonexistent-dir-of-forceskills/bench.json"], "--report: directory"),
    (["--report", "bench.txt"], "--report: '.txt' is not a known extension"),
    (["--pipette-runs", "-1"], "--pipette-runs must be >= 0"),
    (["--cycles", "99"], "--cycles must be at least 100"),
    (["--loop-seconds", "nan"], "--loop-seconds must be >= 0"),
    (["--memory-cycles", "-5"], "--memory-cycles must be >= 0"),
    (["--cpu", "-1"], "cpu must be a core number >= 0"),
    (["--priority", "100"], "priority must be a SCHED_FIFO priority from 1 to 99"),
])
def test_bad_bench_input_is_one_line_and_exit_2_before_anything_runs(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    """A bench takes minutes: a report it could not write, found only at the end, would lose them all."""
    import forceskills.analysis.bench as bench
    from forceskills.cli import main

    def must_not_run(*_a: object, **_k: object) -> dict:
        raise AssertionError("a benchmark ran before the input was checked")

    monkeypatch.setattr(bench, "run_bench", must_not_run)
    assert main(["bench", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_pipette_runs_0_skips_the_pipette(monkeypatch: pytest.MonkeyPatch) -> None:
    """``--pipette-runs 0`` skips the full runs, as ``--loop-seconds 0`` and ``--memory-cycles 0`` skip theirs."""
    def must_not_run(*_a: object, **_k: object) -> dict:
        raise AssertionError("the pipette ran")

    monkeypatch.setattr(scenarios, "run_scenario", must_not_run)
    assert bench_pipette(argparse.Namespace(pipette_runs=0)) == {}


def test_an_interrupted_bench_keeps_what_finished(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
                                                  tmp_path) -> None:
    """Ctrl-C in the 1 kHz loop: the cycle figures measured before it are printed and written, the
    report says where it stopped, one line says so, exit 130; nothing after it runs."""
    import json

    import forceskills.analysis.bench as bench
    import forceskills.analysis.bench_loop as bench_loop
    from forceskills.cli import main

    def interrupted(*_a: object, **_k: object) -> dict:
        raise KeyboardInterrupt

    def must_not_run(*_a: object, **_k: object) -> dict:
        raise AssertionError("a benchmark ran after the interruption")

    monkeypatch.setattr(bench, "run_bench", lambda n: {"machine": {"python": "3"}, "single_arm": {"skipped": "x"},
                                                       "p5": float("nan")})
    monkeypatch.setattr(bench_loop, "bench_loop_1khz", interrupted)
    monkeypatch.setattr(bench_loop, "bench_memory", must_not_run)
    monkeypatch.setattr(bench, "EXTRA_BENCHES", [("the pipette runs", must_not_run)])
    out = tmp_path / "bench.json"
    assert main(["bench", "--loop-seconds", "1", "--report", str(out)]) == 130
    rep = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in a strict JSON report"))
    assert rep == {"machine": {"python": "3"}, "single_arm": {"skipped": "x"}, "p5": None,
                   "interrupted_during": "the 1 kHz loop"}
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["forceskills: bench interrupted during the 1 kHz loop; the report holds what finished before it"]
