"""The campaign's per-cell table (Markdown pipe table), as ``forceskills campaign`` prints it.

Per cell: n trials, the successes, the success rate and its 95 % Wilson
interval, where that interval lies against a target rate (``above``: the
lower end is at or above the target, the cell has shown it; ``spans``: the
trials cannot tell; ``below``: the upper end is under the target, the cell
has shown it misses), the time to complete (mean ± sample standard
deviation, max) and the peak true force (mean, max). The force-bound columns
and the errors column appear when some cell has them.
"""

from __future__ import annotations

from typing import Any

#: the success rate a cell is compared with by default (issue 17: at least 98 % in every cell)
DEFAULT_TARGET = 0.98


def fmt_num(v: Any, digits: int = 3) -> str:
    """A table cell: ``-`` for None, lower-case booleans, ``digits`` significant digits."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        if v == 0:
            return "0"
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def fmt_pct(p: float | None) -> str:
    """A proportion in percent: no decimals when it is a whole percent, one otherwise (97.5 %, not 98 %)."""
    if p is None:
        return "-"
    x = 100.0 * p
    return f"{x:.0f}%" if abs(x - round(x)) < 0.05 else f"{x:.1f}%"


def versus_target(ci: list[float] | None, target: float) -> str:
    """``above``, ``spans`` or ``below``: where the interval ``ci`` lies against ``target``."""
    if ci is None:
        return "-"
    lo, hi = ci
    if lo >= target:
        return "above"
    if hi < target:
        return "below"
    return "spans"


def _time(a: dict[str, Any]) -> str:
    t = a["time_s"]
    if t["mean"] is None:
        return "-"
    text = fmt_num(t["mean"]) + (f" ± {fmt_num(t['std'], 2)}" if t.get("std") is not None else "")
    ok = a.get("successes")
    if isinstance(ok, int) and t.get("n") is not None and t["n"] < ok:  # successes without the time metric
        text += f" ({t['n']} of {ok})"
    return text


def _errors(a: dict[str, Any]) -> str:
    kinds = a.get("failures") or {}
    if not kinds:
        return str(a["errors"]) if a["errors"] else "0"
    return ", ".join(f"{n} {k}" for k, n in sorted(kinds.items()))


def format_table(report: dict[str, Any], target: float = DEFAULT_TARGET) -> str:
    """The aggregate as a Markdown pipe table (one row per cell) with a legend line."""
    agg = report["aggregate"]
    keys = list(report["campaign"]["grid"])
    tpct = fmt_pct(target)
    cols: list[tuple[str, Any]] = [(k, (lambda a, k=k: fmt_num(a["params"][k], 6))) for k in keys]
    cols += [
        ("n", lambda a: str(a["n"])),
        ("ok", lambda a: str(a.get("successes", "-"))),
        ("rate", lambda a: fmt_pct(a["success_rate"])),
        ("95% CI", lambda a: "-" if a.get("success_ci95") is None else
         f"[{fmt_pct(a['success_ci95'][0])}, {fmt_pct(a['success_ci95'][1])}]"),
        (f"vs {tpct}", lambda a: versus_target(a.get("success_ci95"), target)),
        ("time mean ± sd [s]", _time),
        ("time max [s]", lambda a: fmt_num(a["time_s"]["max"])),
        ("peak F mean [N]", lambda a: fmt_num(a["peak_force_N"]["mean"])),
        ("peak F max [N]", lambda a: fmt_num(a["peak_force_N"]["max"])),
    ]
    if any(a["force_bound_margin_N"]["min"] is not None or a["force_bound_violation_N"]["max"] is not None
           for a in agg):
        cols += [("bound margin min [N]", lambda a: fmt_num(a["force_bound_margin_N"]["min"])),
                 ("violation max [N]", lambda a: fmt_num(a["force_bound_violation_N"]["max"]))]
    if any(a["errors"] for a in agg):
        cols.append(("errors", _errors))
    head = [h for h, _ in cols]
    rows = [[f(a) for _, f in cols] for a in agg]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(head, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.rjust(w) for c, w in zip(r, widths)) + " |" for r in rows]
    tm = agg[0]["time_s"]["metric"] if agg else "sim_time_s"
    fm = agg[0]["peak_force_N"]["metric"] if agg else None
    lines.append(f"(ok: successful trials of n; 95% CI: Wilson score interval of the success rate; vs {tpct}: "
                 f"where that interval lies against {tpct}; time: {tm} of the successful trials, mean ± sample "
                 f"standard deviation, (k of n) where only k of them have it; peak force: {fm or 'n/a'})")
    return "\n".join(lines)
