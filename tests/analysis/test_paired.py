"""The paired comparison of a campaign's two arms (analysis/campaign/paired.py, tools/paired_compare.py)."""

from __future__ import annotations

import gzip
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.analysis.campaign.paired import (
    compare_arms,
    format_comparison,
    pair_trials,
    paired_metric,
    t_coverage,
    t_quantile,
)
from forceskills.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]

#: two-sided Student-t quantiles from the published tables (4 decimals): (confidence, df, t)
T_TABLE = [(0.95, 1, 12.7062), (0.95, 2, 4.3027), (0.95, 3, 3.1824), (0.95, 5, 2.5706), (0.95, 10, 2.2281),
           (0.95, 30, 2.0423), (0.95, 120, 1.9799), (0.99, 1, 63.6567), (0.99, 5, 4.0321), (0.99, 10, 3.1693),
           (0.90, 4, 2.1318), (0.90, 60, 1.6706)]


@pytest.mark.parametrize("confidence, df, t", T_TABLE)
def test_t_quantile_matches_the_tables(confidence: float, df: int, t: float) -> None:
    assert t_quantile(confidence, df) == pytest.approx(t, abs=5e-5)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 0.999), st.integers(1, 2000))
def test_t_quantile_inverts_the_coverage(confidence: float, df: int) -> None:
    t = t_quantile(confidence, df)
    assert t_coverage(t, df) == pytest.approx(confidence, abs=1e-10)
    # heavier tails than the normal's, approaching it with df
    assert t >= t_quantile(confidence, df + 1) - 1e-12


def test_the_coverage_is_a_distribution() -> None:
    for df in (1, 2, 3, 7, 50):
        assert t_coverage(0.0, df) == 0.0
        assert t_coverage(1e9, df) == pytest.approx(1.0, abs=1e-9)
        xs = np.linspace(0, 20, 201)
        assert np.all(np.diff([t_coverage(x, df) for x in xs]) >= -1e-15)  # rounding near 1
    with pytest.raises(ValueError):
        t_quantile(0.95, 0)


def _trial(arm: str, seed: int, cell: float, **metrics: float) -> dict:
    return {"params": {"model": arm, "seed": seed, "x": cell}, "metrics": dict(metrics)}


def test_a_constant_shift_is_found_exactly() -> None:
    trials = []
    for seed in range(6):
        for x in (0.0, 1.0):
            f = 0.3 + 0.01 * seed + 0.1 * x
            trials += [_trial("fast", seed, x, F=f + 0.002, T=1.5 * 1.03), _trial("slow", seed, x, F=f, T=1.5)]
    c = compare_arms({"trials": trials}, "model", "fast", "slow", ["F"], ["T"])
    assert c.pairs == 12 and c.unpaired == 0
    f, t = c.metrics
    assert f.diff_mean == pytest.approx(0.002) and f.diff_sd == pytest.approx(0.0, abs=1e-15)
    assert f.diff_ci == pytest.approx((0.002, 0.002))
    assert f.range_a == pytest.approx((0.302, 0.452)) and f.range_b == pytest.approx((0.3, 0.45))
    assert f.min_diff == pytest.approx(0.002) and f.max_diff == pytest.approx(0.002)
    assert t.relative and t.diff_mean == pytest.approx(0.03)
    text = format_comparison(c)
    assert "| F | 12 |" in text and "+3.0000 %" in text


def test_pairs_are_matched_on_every_other_parameter() -> None:
    trials = [_trial("a", 0, 0.0, F=1.0), _trial("b", 0, 0.0, F=2.0),
              _trial("a", 1, 0.0, F=1.0),  # no partner
              _trial("b", 0, 1.0, F=2.0),  # no partner: another cell
              _trial("c", 0, 0.0, F=9.0)]  # a third arm is not either
    pairs, unpaired = pair_trials(trials, "model", "a", "b")
    assert len(pairs) == 1 and unpaired == 2
    assert pairs[0][0]["metrics"]["F"] == 1.0 and pairs[0][1]["metrics"]["F"] == 2.0


def test_an_arm_is_named_by_its_text_or_its_number() -> None:
    trials = [{"params": {"k": v, "seed": s}, "metrics": {"F": float(s) + (v == 1300.0)}}
              for v in (1300.0, 1600.0) for s in range(3)]
    for a in ("1300", "1300.0", "1.3e3"):
        c = compare_arms({"trials": trials}, "k", a, "1600", ["F"])
        assert c.pairs == 3 and c.metrics[0].diff_mean == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="partner"):
        compare_arms({"trials": trials}, "k", "fast", "1600", ["F"])


def test_non_finite_and_missing_values_are_left_out() -> None:
    trials = [_trial("a", s, 0.0, F=v) for s, v in enumerate([1.0, math.nan, 3.0, 4.0])]
    trials += [_trial("b", s, 0.0, F=v) for s, v in enumerate([1.5, 2.0, math.inf, 3.0])]
    trials.append({"params": {"model": "a", "seed": 9, "x": 0.0}, "metrics": {}})
    trials.append({"params": {"model": "b", "seed": 9, "x": 0.0}, "metrics": {"F": True}})  # not a number
    pairs, _ = pair_trials(trials, "model", "a", "b")
    m = paired_metric(pairs, "F")
    assert m.n == 2 and m.diff_mean == pytest.approx(((1.0 - 1.5) + (4.0 - 3.0)) / 2)


def test_bad_input_is_a_config_error() -> None:
    trials = [_trial("a", 0, 0.0, F=1.0), _trial("b", 0, 0.0, F=2.0)]
    with pytest.raises(ConfigError, match="no trial has the parameter"):
        compare_arms({"trials": trials}, "nokey", "a", "b", ["F"])
    with pytest.raises(ConfigError, match="at least 2"):
        compare_arms({"trials": trials}, "model", "a", "b", ["F"])
    with pytest.raises(ConfigError, match="partner"):
        compare_arms({"trials": trials}, "model", "a", "zz", ["F"])
    with pytest.raises(ConfigError, match="differ"):
        compare_arms({"trials": trials}, "model", "a", "a", ["F"])
    with pytest.raises(ConfigError, match="campaign report"):
        compare_arms({}, "model", "a", "b", ["F"])
    with pytest.raises(ConfigError, match="metric"):
        compare_arms({"trials": trials}, "model", "a", "b", [])


def test_the_interval_covers_the_true_difference_at_its_rate() -> None:
    """Brute force: 4000 simulated paired campaigns of 8 pairs (a common per-trial spread much
    larger than the difference, as offsets and noise are); the 95 % interval of the mean
    difference covers the true one in 95 % of them (binomial sd 0.34 %)."""
    rng = np.random.default_rng(7)
    true, n, runs, covered = 0.01, 8, 4000, 0
    for _ in range(runs):
        base = rng.normal(0.3, 0.05, n)
        a = base + true + rng.normal(0, 0.01, n)
        b = base + rng.normal(0, 0.01, n)
        trials = [_trial("a", i, 0.0, F=float(a[i])) for i in range(n)]
        trials += [_trial("b", i, 0.0, F=float(b[i])) for i in range(n)]
        pairs, _ = pair_trials(trials, "model", "a", "b")
        lo, hi = paired_metric(pairs, "F").diff_ci
        covered += lo <= true <= hi
    assert covered / runs == pytest.approx(0.95, abs=0.012)


def test_the_tool_reads_a_gzipped_report_and_exits_2_on_bad_input(tmp_path: Path) -> None:
    trials = []
    for s in range(5):
        trials += [_trial("a", s, 0.0, F=1.0 + s), _trial("b", s, 0.0, F=1.0 + s - 0.5 * (s % 2))]
    path = tmp_path / "r.json.gz"
    path.write_bytes(gzip.compress(json.dumps({"campaign": {}, "trials": trials}).encode()))
    tool = [sys.executable, str(ROOT / "tools" / "paired_compare.py"), str(path), "--key", "model", "--a", "a",
            "--b", "b"]
    ok = subprocess.run(tool + ["--metric", "F"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "5 pairs" in ok.stdout and "| F | 5 |" in ok.stdout
    bad = subprocess.run(tool + ["--metric", "G"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "'G'" in bad.stderr
    missing = subprocess.run(tool[:2] + [str(tmp_path / "none.json")] + tool[3:] + ["--metric", "F"],
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "cannot read" in missing.stderr
