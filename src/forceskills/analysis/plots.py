"""Figures of a run: time series with state bands (the style of the paper's Fig. 8 and Fig. 10)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from forceskills.errors import ConfigError


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ConfigError("plots need matplotlib: pip install 'forceskills[plot]'") from None
    return plt


def state_colours(states: Sequence[str]) -> dict[str, Any]:
    """A colour per state: tab10 up to 10 states, tab20 up to 20 (they repeat only past 20)."""
    cmap = _pyplot().get_cmap("tab10" if len(states) <= 10 else "tab20")
    return {s: cmap(i % cmap.N) for i, s in enumerate(states)}


def state_bands(trace: Sequence[dict[str, Any]], t_end: float) -> list[tuple[float, float, str]]:
    """(t0, t1, state) intervals from a trace of (t, state, reason) entries."""
    bands = []
    for i, e in enumerate(trace):
        t1 = trace[i + 1]["t"] if i + 1 < len(trace) else t_end
        if t1 > e["t"]:
            bands.append((float(e["t"]), float(t1), str(e["state"])))
    return bands


def plot_run(path: str | Path, report: dict[str, Any], series: dict[str, np.ndarray],
             lines: Sequence[tuple[str, float, str]] = (), panels: Sequence[Sequence[str]] | None = None,
             title: str | None = None) -> None:
    """One panel per group of series (default: one per series), shared time axis,
    the program's states as shaded bands, reference lines dashed."""
    plt = _pyplot()
    if "t" not in series or len(series["t"]) == 0:
        raise ConfigError("this run recorded no time series to plot")
    t = np.asarray(series["t"])
    names = [k for k in series if k != "t"]
    groups = [list(g) for g in panels] if panels else [[n] for n in names]
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 2.3 * len(groups) + 0.6), sharex=True, squeeze=False)
    bands = state_bands(report.get("trace", []), float(t[-1]))
    states = sorted({b[2] for b in bands})
    colours = state_colours(states)
    for ax, group in zip(axes[:, 0], groups):
        for t0, t1, s in bands:
            ax.axvspan(t0, t1, color=colours[s], alpha=0.10, lw=0)
        for name in group:
            if name in series:
                ax.plot(t, series[name], lw=1.2, label=name)
        for sname, val, label in lines:
            if sname in group:
                ax.axhline(val, ls="--", lw=1.0, color="k", alpha=0.6)
                ax.annotate(label, (t[0], val), fontsize=7, va="bottom")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    for s in states:
        axes[0, 0].plot([], [], color=colours[s], alpha=0.4, lw=6, label=f"state: {s}")
    axes[0, 0].legend(fontsize=7, loc="upper right", ncol=2)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title or f"{report['scenario']}: {'PASS' if report['success'] else 'FAIL'}")
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)
