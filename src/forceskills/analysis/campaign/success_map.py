"""The success map of a campaign report (``forceskills campaign --plot FILE.png``).

A heat map over two grid keys (``x_offset_mm`` against ``phi_offset_deg`` when
both are in the grid, else the first two grid keys): colour = success rate of
the trials of the cell; text = successes of trials, the 95 % Wilson interval
of the rate and the largest peak true force of the cell; a dotted frame marks
a cell whose interval reaches below the target rate (it has not shown the
target), hatching one whose interval lies entirely below it (it has shown it
misses). One panel per value of a third key (``program`` when it is in the
grid, else the third grid key), side by side: the framework's program beside
the robot-level baseline. Trials that differ in further grid keys are pooled.

Drawn with matplotlib's Agg canvas (no display, no global backend change).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from forceskills.analysis.campaign.stats import wilson_interval
from forceskills.analysis.campaign.table import DEFAULT_TARGET, fmt_pct, versus_target
from forceskills.errors import ConfigError
from forceskills.output_paths import check_writable

#: preferred (x, y) keys of the map
PREFERRED_AXES: tuple[str, str] = ("x_offset_mm", "phi_offset_deg")
#: preferred key of the panels
PREFERRED_PANEL = "program"


def choose_axes(grid_keys: Sequence[str], requested: str | None = None) -> tuple[str, str | None, str | None]:
    """``(x, y, panel)`` grid keys of the map (``y``/``panel`` None when the grid has too few keys)."""
    keys = list(grid_keys)
    if requested:
        parts = [p.strip() for p in requested.split(",") if p.strip()]
        if not 1 <= len(parts) <= 3:
            raise ConfigError(f"--plot-axes expects X,Y[,PANEL], got '{requested}'")
        for p in parts:
            if p not in keys:
                raise ConfigError(f"--plot-axes: '{p}' is not a grid key (grid keys: {', '.join(keys) or 'none'})")
        if len(set(parts)) != len(parts):
            raise ConfigError(f"--plot-axes: a key given twice in '{requested}'")
        parts += [None] * (3 - len(parts))  # type: ignore[list-item]
        return parts[0], parts[1], parts[2]
    if not keys:
        raise ConfigError("--plot needs at least one --grid key")
    y: str | None
    if all(k in keys for k in PREFERRED_AXES):
        x, y = PREFERRED_AXES
    else:
        rest0 = [k for k in keys if k != PREFERRED_PANEL] or keys
        x = rest0[0]
        y = rest0[1] if len(rest0) > 1 else None
    rest = [k for k in keys if k not in (x, y)]
    panel = PREFERRED_PANEL if PREFERRED_PANEL in rest else (rest[0] if rest else None)
    return x, y, panel


def check_plot_args(spec: Any, path: str | Path, requested: str | None) -> None:
    """Fail early (before running) on a bad ``--plot`` / ``--plot-axes`` or a missing matplotlib."""
    choose_axes(list(spec.grid), requested)
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise ConfigError(f"--plot: the success map is a PNG: expected FILE.png, got '{path}'")
    check_writable("--plot", p)
    _matplotlib()


def _matplotlib() -> Any:
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError("--plot needs matplotlib: pip install 'forceskills[plot]'") from None
    return Figure, FigureCanvasAgg


def _label(v: Any) -> str:
    if isinstance(v, str) and ("/" in v or v.endswith(".task")):
        return Path(v).name
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _peak(t: dict[str, Any], metric: str | None) -> float | None:
    if not metric or "error" in t:
        return None
    v = (t.get("metrics") or {}).get(metric)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        return None
    return float(v)


def success_grid(report: dict[str, Any], x: str, y: str | None, panel: str | None,
                 target: float = DEFAULT_TARGET) -> dict[str, Any]:
    """Per panel value, the ``[row][col]`` success rates, intervals, peak forces and trial counts of the map.

    Each panel has ``rate`` (NaN where no trial ran), ``successes``, ``n``,
    ``ci`` (``[lo, hi]`` or None), ``versus`` (``above``/``spans``/``below``
    against ``target``, ``-`` without trials) and ``peak``.
    """
    grid = report["campaign"]["grid"]
    cells = {a["cell"]: a["params"] for a in report["aggregate"]}
    fmetric = next((a["peak_force_N"]["metric"] for a in report["aggregate"] if a["peak_force_N"]["metric"]),
                   None)
    xs = list(grid[x])
    ys = list(grid[y]) if y else [None]
    ps = list(grid[panel]) if panel else [None]
    acc: dict[tuple[int, int, int], list[dict[str, Any]]] = {}
    for t in report["trials"]:
        cp = cells.get(int(t["cell"]))
        if cp is None:
            continue
        key = (ps.index(cp[panel]) if panel else 0, ys.index(cp[y]) if y else 0, xs.index(cp[x]))
        acc.setdefault(key, []).append(t)
    panels = []
    for pi, pv in enumerate(ps):
        rate = [[math.nan] * len(xs) for _ in ys]
        peak: list[list[float | None]] = [[None] * len(xs) for _ in ys]
        count = [[0] * len(xs) for _ in ys]
        wins = [[0] * len(xs) for _ in ys]
        ci: list[list[list[float] | None]] = [[None] * len(xs) for _ in ys]
        versus = [["-"] * len(xs) for _ in ys]
        for yi in range(len(ys)):
            for xi in range(len(xs)):
                ts = acc.get((pi, yi, xi), [])
                if ts:
                    k = sum(bool(t.get("success")) for t in ts)
                    rate[yi][xi] = k / len(ts)
                    fs = [f for t in ts if (f := _peak(t, fmetric)) is not None]
                    peak[yi][xi] = max(fs) if fs else None
                    count[yi][xi] = len(ts)
                    wins[yi][xi] = k
                    ci[yi][xi] = list(wilson_interval(k, len(ts)))
                    versus[yi][xi] = versus_target(ci[yi][xi], target)
        panels.append({"value": pv, "rate": rate, "peak": peak, "n": count, "successes": wins, "ci": ci,
                       "versus": versus})
    return {"x": x, "y": y, "panel": panel, "xs": xs, "ys": ys, "panels": panels, "peak_metric": fmetric,
            "target": target}


def plot_success_map(report: dict[str, Any], path: str | Path, axes: str | None = None,
                     target: float = DEFAULT_TARGET) -> dict[str, Any]:
    """Draw the success map of ``report`` into the PNG ``path``; returns what was drawn.

    The result has ``x``, ``y``, ``panel`` (the keys), ``panels`` (one
    label per panel) and ``marked`` (per panel, the ``(x, y)`` values of the
    cells whose interval reaches below ``target``).
    """
    Figure, FigureCanvasAgg = _matplotlib()
    from matplotlib.patches import Rectangle

    x, y, panel = choose_axes(list(report["campaign"]["grid"]), axes)
    data = success_grid(report, x, y, panel, target)
    xs, ys, panels = data["xs"], data["ys"], data["panels"]
    nx, ny, npan = len(xs), len(ys), len(panels)
    w = max(3.5, 1.15 * nx + 1.6)
    h = max(2.6, 0.85 * ny + 1.8)
    fig = Figure(figsize=(w * npan + 1.2, h), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(1, npan, squeeze=False)[0]
    import matplotlib as mpl

    cmap = mpl.colormaps["RdYlGn"].with_extremes(bad="#d0d0d0")
    img = None
    labels: list[str] = []
    marked: list[list[tuple[Any, Any]]] = []
    unit = " N"
    for ax, pan in zip(axs, panels):
        import numpy as np

        rate = np.array(pan["rate"], dtype=float)
        img = ax.imshow(np.ma.masked_invalid(rate), cmap=cmap, vmin=0.0, vmax=1.0, origin="lower",
                        aspect="auto")
        marks: list[tuple[Any, Any]] = []
        for yi in range(ny):
            for xi in range(nx):
                r = rate[yi, xi]
                if math.isnan(r):
                    ax.text(xi, yi, "n/a", ha="center", va="center", fontsize=8, color="#555555")
                    continue
                pk = pan["peak"][yi][xi]
                lo, hi = pan["ci"][yi][xi]
                txt = (f"{pan['successes'][yi][xi]}/{pan['n'][yi][xi]}\n[{fmt_pct(lo)}, {fmt_pct(hi)}]"
                       + (f"\n{pk:.3g}{unit}" if pk is not None else ""))
                ax.text(xi, yi, txt, ha="center", va="center", fontsize=7,
                        color="white" if (r <= 0.2 or r >= 0.8) else "black")
                verdict = pan["versus"][yi][xi]
                if verdict in ("spans", "below"):
                    marks.append((xs[xi], ys[yi]))
                    ax.add_patch(Rectangle((xi - 0.47, yi - 0.47), 0.94, 0.94, fill=False, ec="black",
                                           ls=":", lw=1.3))
                if verdict == "below":
                    ax.add_patch(Rectangle((xi - 0.5, yi - 0.5), 1.0, 1.0, fill=False, ec="#00000066",
                                           lw=0.0, hatch="///"))
        marked.append(marks)
        ax.set_xticks(range(nx), [_label(v) for v in xs])
        ax.set_yticks(range(ny), [_label(v) for v in ys] if y else [""])
        ax.set_xlabel(x)
        if y:
            ax.set_ylabel(y)
        label = f"{panel} = {_label(pan['value'])}" if panel else report["scenario"]
        labels.append(label)
        ax.set_title(label, fontsize=10)
    if img is not None:
        fig.colorbar(img, ax=list(axs), label="success rate", shrink=0.9)
    pm = data["peak_metric"]
    tp = fmt_pct(target)
    fig.suptitle(f"{report['scenario']}: successes/trials, 95 % Wilson interval"
                 + (f", max {pm}" if pm else "") + f"\ndotted: interval reaches below {tp}; "
                 f"hatched: interval entirely below {tp}", fontsize=9)
    fig.savefig(str(path), format="png")
    return {"x": x, "y": y, "panel": panel, "panels": labels, "marked": marked}
