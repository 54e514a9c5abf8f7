"""The per-cell aggregate of a campaign's trials: success with its interval, time, force, bound, metrics.

Generic over the scenarios: the named aggregates are filled from the first
metric present among known names (:data:`TIME_METRICS`,
:data:`PEAK_FORCE_METRICS`, ...), every other metric is summarised by type.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from forceskills.analysis.campaign.records import failure_of
from forceskills.analysis.campaign.spec import CampaignSpec
from forceskills.analysis.campaign.stats import summary, wilson_interval

#: metric names taken as the time to complete, in order of preference
TIME_METRICS: tuple[str, ...] = ("insertion_time_s", "time_to_complete_s", "completion_time_s",
                                 "assembly_time_s", "time_s")
#: metric names taken as the peak true force, in order of preference
PEAK_FORCE_METRICS: tuple[str, ...] = ("peak_force_N", "force_max_N")
#: metric names a scenario may report its own force-bound violation under
VIOLATION_METRICS: tuple[str, ...] = ("force_bound_violation_N",)
#: parameter names of the force bound (lower, upper)
BOUND_PARAMS: tuple[tuple[str, str], ...] = (("f_min_N", "f_max_N"), ("f_min", "f_max"))


def _num(v: Any) -> float | None:
    """A finite number (not a bool), or None."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _pick_metric(trials: Iterable[dict[str, Any]], names: Sequence[str]) -> str | None:
    present: set[str] = set()
    for t in trials:
        present.update(k for k, v in (t.get("metrics") or {}).items() if _num(v) is not None)
    for n in names:
        if n in present:
            return n
    return None


def time_metric(trials: Sequence[dict[str, Any]]) -> str:
    """The metric taken as the time to complete (``sim_time_s`` when the scenario reports none)."""
    name = _pick_metric(trials, TIME_METRICS)
    if name is None:  # any other "..._time_s" metric
        present = sorted({k for t in trials for k, v in (t.get("metrics") or {}).items()
                          if k.endswith("_time_s") and k != "wall_time_s" and _num(v) is not None})
        name = present[0] if present else None
    return name or "sim_time_s"


def trial_time(t: dict[str, Any], metric: str) -> float | None:
    """The trial's time to complete by the campaign's one ``metric`` (None where the trial has none:
    a trial without it is left out of the mean, not given its whole simulated time instead)."""
    if metric == "sim_time_s":
        return _num(t.get("sim_time_s"))
    return _num((t.get("metrics") or {}).get(metric))


def force_bound_margin(t: dict[str, Any]) -> float | None:
    """How far inside ``[f_min, f_max]`` the true force stayed (negative: outside), if known."""
    m, p = t.get("metrics") or {}, t.get("params") or {}
    fmin, fmax = _num(m.get("force_min_N")), _num(m.get("force_max_N"))
    for lo_k, hi_k in BOUND_PARAMS:
        lo, hi = _num(p.get(lo_k)), _num(p.get(hi_k))
        if lo is not None and hi is not None and (fmin is not None or fmax is not None):
            margins = []
            if fmin is not None:
                margins.append(fmin - lo)
            if fmax is not None:
                margins.append(hi - fmax)
            return min(margins)
    return None


def force_bound_violation(t: dict[str, Any]) -> float | None:
    """How far the true force left ``[f_min, f_max]`` (0 inside), or the scenario's own figure."""
    margin = force_bound_margin(t)
    if margin is not None:
        return max(0.0, -margin)
    m = t.get("metrics") or {}
    for k in VIOLATION_METRICS:
        v = _num(m.get(k))
        if v is not None:
            return v
    return None


def aggregate(spec: CampaignSpec, trials: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per cell (finished trials only).

    ``n`` trials, ``successes``, ``success_rate`` and ``success_ci95`` (the
    95 % Wilson interval ``[lo, hi]``; None without trials); ``errors`` (the
    trials without a scenario report) and ``failures`` (their count per
    :class:`~forceskills.analysis.campaign.records.TrialFailure`); ``time_s``
    (n/mean/std/min/max over the successful trials, from the metric named in
    ``time_s.metric``); ``peak_force_N`` (n/mean/std/max); ``force_bound_violation_N``
    (mean/max, 0 inside the bound) and ``force_bound_margin_N`` (min);
    ``metrics``: every numeric metric's mean/min/max and every boolean
    metric's rate.
    """
    tmetric = time_metric(trials)
    fmetric = _pick_metric(trials, PEAK_FORCE_METRICS)
    by_cell: dict[int, list[dict[str, Any]]] = {}
    for t in trials:
        by_cell.setdefault(int(t["cell"]), []).append(t)
    out: list[dict[str, Any]] = []
    for c, cell in enumerate(spec.cells()):
        ts = by_cell.get(c, [])
        ran = [t for t in ts if failure_of(t) is None]
        k = sum(bool(t.get("success")) for t in ts)
        failures: dict[str, int] = {}
        for t in ts:
            f = failure_of(t)
            if f is not None:
                failures[f.value] = failures.get(f.value, 0) + 1
        entry: dict[str, Any] = {
            "cell": c, "params": cell, "n": len(ts), "successes": k,
            "success_rate": k / len(ts) if ts else None,
            "success_ci95": list(wilson_interval(k, len(ts))) if ts else None,
            "errors": len(ts) - len(ran), "failures": failures,
        }
        times = [v for t in ran if t.get("success") and (v := trial_time(t, tmetric)) is not None]
        entry["time_s"] = {"metric": tmetric, "n": len(times), **summary(times, "mean", "std", "min", "max")}
        forces = [v for t in ran if fmetric and (v := _num(t["metrics"].get(fmetric))) is not None]
        entry["peak_force_N"] = {"metric": fmetric, "n": len(forces), **summary(forces, "mean", "std", "max")}
        viol = [v for t in ran if (v := force_bound_violation(t)) is not None]
        entry["force_bound_violation_N"] = summary(viol, "mean", "max")
        margins = [v for t in ran if (v := force_bound_margin(t)) is not None]
        entry["force_bound_margin_N"] = summary(margins, "min")
        entry["metrics"] = _metric_summaries(ran)
        out.append(entry)
    return out


def _metric_summaries(trials: Sequence[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    metrics: dict[str, dict[str, float | None]] = {}
    names: list[str] = []
    for t in trials:
        names.extend(k for k in t["metrics"] if k not in names)
    for k in names:
        vals = [t["metrics"][k] for t in trials if k in t["metrics"]]
        bools = [v for v in vals if isinstance(v, (bool, np.bool_))]
        nums = [f for v in vals if (f := _num(v)) is not None]
        if bools and len(bools) == len(vals):
            metrics[k] = {"rate": sum(map(bool, bools)) / len(bools)}
        elif nums:
            metrics[k] = summary(nums, "mean", "min", "max")
    return metrics
