"""Paired comparison of a campaign's two arms: the same trials run two ways.

A campaign with a two-valued grid key (``--grid contact_model=fast,detailed``) and
common seeding runs every trial of one arm again in the other: the same cell
otherwise, the same seed, the same random draws. Comparing the arms trial by
trial takes the trials' own spread (offsets, noise) out of the difference:

* the **paired difference** d_i = a_i − b_i (or (a_i − b_i) / b_i with
  ``relative``), its mean with a Student-t interval,
  mean ± t_{n−1} s_d / √n (``confidence``, 95 % by default), its standard
  deviation and its largest magnitude;
* the **extremes** over each arm (min and max of the metric over its trials: a
  band such as the cap's true force over a whole campaign) and their
  differences. No interval is given for these: an extreme of n trials rests on
  one or two of them, and a percentile bootstrap, the usual resort, is not
  consistent for a sample's minimum or maximum (it puts the estimate at an end
  of its own interval).

Trials are paired on every parameter but the key (their ``params``, the seed
included); a trial without a partner is counted, not used.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from forceskills.analysis.campaign.stats import CONFIDENCE, z_score
from forceskills.errors import ConfigError


def t_coverage(t: float, df: int) -> float:
    """P(|T| <= t) for Student's T with ``df`` (integer) degrees of freedom, in closed form
    (Abramowitz & Stegun 26.7.3-26.7.4: θ = atan(t / √df), a finite series in cos θ)."""
    if df < 1:
        raise ValueError(f"df must be at least 1, got {df}")
    theta = math.atan(abs(t) / math.sqrt(df))
    c2 = math.cos(theta) ** 2
    s = math.sin(theta)
    if df % 2 == 1:
        if df == 1:
            return 2.0 * theta / math.pi
        term, acc = math.cos(theta), math.cos(theta)
        for k in range(2, df - 1, 2):  # cos θ (1 + 2/3 cos² θ + 2·4/(3·5) cos⁴ θ + ...)
            term *= c2 * k / (k + 1)
            acc += term
        return 2.0 / math.pi * (theta + s * acc)
    term, acc = 1.0, 1.0
    for k in range(1, df - 2, 2):  # 1 + 1/2 cos² θ + 1·3/(2·4) cos⁴ θ + ...
        term *= c2 * k / (k + 1)
        acc += term
    return s * acc


def t_quantile(confidence: float, df: int) -> float:
    """The two-sided Student-t quantile: the t with P(|T| <= t) = ``confidence``. Newton's method on
    :func:`t_coverage` from the Cornish-Fisher expansion of the normal quantile in 1/df (A&S
    26.7.5); above 1000 degrees of freedom the expansion alone (its error there is below 1e-13)."""
    if df < 1:
        raise ValueError(f"df must be at least 1, got {df}")
    z = z_score(confidence)
    z2 = z * z
    g1 = (z2 + 1.0) * z / 4.0
    g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0
    g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0
    g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0
    t = z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4
    if df > 1000:
        return t
    if df == 1:
        return math.tan(math.pi * confidence / 2.0)
    # the density of |T|: 2 Γ((df+1)/2) / (√(df π) Γ(df/2)) (1 + t²/df)^(-(df+1)/2)
    c = 2.0 * math.exp(math.lgamma((df + 1) / 2.0) - math.lgamma(df / 2.0)) / math.sqrt(df * math.pi)
    for _ in range(50):
        step = (t_coverage(t, df) - confidence) / (c * (1.0 + t * t / df) ** (-(df + 1) / 2.0))
        t -= step
        if abs(step) <= 1e-14 * t:
            break
    return t


@dataclass(frozen=True)
class PairedMetric:
    """One metric compared over the pairs (``relative``: the differences are (a − b) / b)."""

    metric: str
    n: int
    relative: bool
    mean_a: float
    mean_b: float
    diff_mean: float
    diff_ci: tuple[float, float]
    diff_sd: float
    diff_max_abs: float
    #: (min, max) of the metric over each arm's paired trials
    range_a: tuple[float, float]
    range_b: tuple[float, float]
    #: min_a − min_b and max_a − max_b
    min_diff: float
    max_diff: float


@dataclass(frozen=True)
class PairedComparison:
    key: str
    a: str
    b: str
    pairs: int
    unpaired: int
    confidence: float
    metrics: list[PairedMetric]


def _same(value: Any, label: str) -> bool:
    """A parameter's value is the arm given on the command line: the same text, or the same number
    (``1300`` names the grid's 1300.0)."""
    if str(value) == label:
        return True
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            return float(label) == float(value)
        except ValueError:
            return False
    return False


def pair_trials(trials: Sequence[dict[str, Any]], key: str, a: str, b: str) -> tuple[list[tuple[dict[str, Any],
                                                                                             dict[str, Any]]], int]:
    """The trials of arm ``a`` and arm ``b`` (``params[key]``) matched on all their other parameters;
    the second value counts the trials of either arm without a partner (or with two)."""
    if a == b:
        raise ConfigError(f"the two arms must differ, got '{a}' twice")
    arms: dict[str, dict[str, list[dict[str, Any]]]] = {a: {}, b: {}}
    seen_key = False
    for t in trials:
        params = t.get("params") or {}
        if key not in params:
            continue
        seen_key = True
        arm = a if _same(params[key], a) else b if _same(params[key], b) else None
        if arm is None:
            continue
        ident = repr(sorted((k, repr(v)) for k, v in params.items() if k != key))
        arms[arm].setdefault(ident, []).append(t)
    if not seen_key:
        raise ConfigError(f"no trial has the parameter '{key}'")
    pairs, unpaired = [], 0
    for ident in sorted(set(arms[a]) | set(arms[b])):
        ta, tb = arms[a].get(ident, []), arms[b].get(ident, [])
        if len(ta) == 1 and len(tb) == 1:
            pairs.append((ta[0], tb[0]))
        else:
            unpaired += len(ta) + len(tb)
    return pairs, unpaired


def _value(t: dict[str, Any], metric: str) -> float | None:
    v = (t.get("metrics") or {}).get(metric)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def paired_metric(pairs: Sequence[tuple[dict[str, Any], dict[str, Any]]], metric: str, relative: bool = False,
                  confidence: float = CONFIDENCE) -> PairedMetric:
    """``metric`` compared over the pairs where both trials have a finite value (ConfigError for fewer
    than two such pairs; a relative comparison also skips pairs whose b value is 0)."""
    va, vb = [], []
    for ta, tb in pairs:
        x, y = _value(ta, metric), _value(tb, metric)
        if x is None or y is None or (relative and y == 0.0):
            continue
        va.append(x)
        vb.append(y)
    n = len(va)
    if n < 2:
        raise ConfigError(f"metric '{metric}': {n} pair(s) with finite values, at least 2 needed")
    A, B = np.array(va), np.array(vb)
    d = (A - B) / B if relative else A - B
    mean = float(d.mean())
    sd = float(d.std(ddof=1))
    half = t_quantile(confidence, n - 1) * sd / math.sqrt(n)
    return PairedMetric(metric=metric, n=n, relative=relative, mean_a=float(A.mean()), mean_b=float(B.mean()),
                        diff_mean=mean, diff_ci=(mean - half, mean + half), diff_sd=sd,
                        diff_max_abs=float(np.abs(d).max()), range_a=(float(A.min()), float(A.max())),
                        range_b=(float(B.min()), float(B.max())), min_diff=float(A.min() - B.min()),
                        max_diff=float(A.max() - B.max()))


def compare_arms(report: dict[str, Any], key: str, a: str, b: str, metrics: Sequence[str],
                 relative: Sequence[str] = (), confidence: float = CONFIDENCE) -> PairedComparison:
    """Every metric of ``metrics`` (absolute differences) and ``relative`` (relative ones) over the pairs
    of a campaign report's arms ``a`` and ``b`` of ``key``."""
    trials = report.get("trials")
    if not isinstance(trials, list):
        raise ConfigError("not a campaign report (no 'trials' list)")
    if not metrics and not relative:
        raise ConfigError("name at least one metric")
    pairs, unpaired = pair_trials(trials, key, a, b)
    if not pairs:
        raise ConfigError(f"no trial of {key}={a} has a partner with {key}={b} (seeding must be common)")
    out = [paired_metric(pairs, m, False, confidence) for m in metrics]
    out += [paired_metric(pairs, m, True, confidence) for m in relative]
    return PairedComparison(key=key, a=a, b=b, pairs=len(pairs), unpaired=unpaired, confidence=confidence,
                            metrics=out)


def format_comparison(c: PairedComparison) -> str:
    """The comparison as a Markdown table (relative metrics in %)."""
    pc = f"{100 * c.confidence:g} %"
    lines = [f"{c.key}: {c.a} (a) against {c.b} (b), {c.pairs} pairs"
             + (f", {c.unpaired} trials without a partner" if c.unpaired else ""),
             "",
             f"| metric | n | mean a | mean b | a − b, mean [{pc} CI] | sd | max abs | min a / min b | "
             "min a − min b | max a / max b | max a − max b |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m in c.metrics:
        s = 100.0 if m.relative else 1.0
        u = " %" if m.relative else ""
        lines.append(
            f"| {m.metric}{' (relative)' if m.relative else ''} | {m.n} | {m.mean_a:.4g} | {m.mean_b:.4g} | "
            f"{s * m.diff_mean:+.4f}{u} [{s * m.diff_ci[0]:+.4f}, {s * m.diff_ci[1]:+.4f}] | {s * m.diff_sd:.4f}{u} | "
            f"{s * m.diff_max_abs:.4f}{u} | {m.range_a[0]:.4f} / {m.range_b[0]:.4f} | "
            f"{m.min_diff:+.4f} | {m.range_a[1]:.4f} / {m.range_b[1]:.4f} | {m.max_diff:+.4f} |")
    return "\n".join(lines)
