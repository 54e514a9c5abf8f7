"""``forceskills run NAME`` and ``forceskills scenarios``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def print_summary(report: dict[str, Any]) -> None:
    print(f"scenario {report['scenario']}: {'PASS' if report['success'] else 'FAIL'}")
    if report.get("trace"):
        print("  states:")
        for e in report["trace"]:
            print(f"    {e['t']:8.3f} s  {e['state']:<24} {e.get('reason', '')}")
    print("  metrics:")
    for k, v in report["metrics"].items():
        print(f"    {k:<28} {_fmt(v)}")
    c = report["controller"]
    cu = c["cycle_us"]
    print(f"  controller: {c['cycles']} cycles, median {cu['median']:.0f} us, p99 {cu['p99']:.0f} us, "
          f"max {cu['max']:.0f} us, flagged cycles {c['qp_failures']}")
    reasons = c.get("failure_reasons") or {}
    if reasons:
        print("    flagged: " + ", ".join(f"{k} x{v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])))
    groups = c.get("infeasible_groups") or {}
    if groups:
        print("    infeasible: " + ", ".join(f"{k} x{v}" for k, v in sorted(groups.items(), key=lambda kv: -kv[1])))
    if c.get("scaled_cycles"):
        print(f"    slowed along their direction (the joints could not follow): {c['scaled_cycles']} cycles")
    if c.get("kernels_compiled_in_loop"):
        print(f"    compiled inside the loop (each a late cycle; docs/realtime.md): "
              f"{c['kernels_compiled_in_loop']} kernels")
    if c["cycles"] and c["qp_failures"] >= c["cycles"]:
        print("    the robot never moved on its own commands: every cycle was rejected (the reasons above)")
    safety = report.get("safety") or {}
    if safety.get("fault_reason"):
        print(f"  fault: {safety['fault_reason']}: {safety.get('fault_detail', '')} "
              f"(the program ended in '{safety.get('final_state', '')}')")
    checks = [(k, safety.get(k, 0)) for k in ("bad_samples", "held_cycles", "unknown_wrench_cycles",
                                              "rejected_commands", "nonfinite_commands")]
    if any(v for _, v in checks):
        print("  safety: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in checks if v))
        for k in ("first_bad_sample", "first_unknown_wrench", "first_rejected_command"):
            if safety.get(k):
                print(f"    {k.replace('_', ' ')}: {safety[k]}")
    print(f"  simulated {report['sim_time_s']:.3f} s in {report['wall_time_s']:.2f} s wall")
    print(f"  result: {'PASS' if report['success'] else 'FAIL'}")


class _Progress:
    """One progress line on stderr, rewritten in place (a plain line per update when not a TTY)."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.last = -1.0

    def __call__(self, sim_t: float, total_t: float, state: str) -> None:
        wall = time.perf_counter() - self.t0
        if not self.tty and wall - self.last < 2.0:
            return
        self.last = wall
        pct = 100.0 * sim_t / total_t if total_t > 0 else 0.0
        line = f"  t = {sim_t:7.2f} s ({pct:3.0f}% of max {total_t:g} s)  {state:<26} wall {wall:6.1f} s"
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.tty:
            print(file=sys.stderr)


def _cmd_run(args: argparse.Namespace) -> int:
    from forceskills.scenarios.outputs import check_outputs
    from forceskills.scenarios.registry import (
        RunOptions,
        get_scenario,
        parse_sets,
        report_json,
        run_scenario,
        strict,
    )

    sc = get_scenario(args.name)
    params = parse_sets(sc, args.set or [])
    # every output is checked before the run: a failure is one line, exit 2, not a traceback after it
    check_outputs(report=args.report, log=args.log, plot=args.plot, video=args.video, viewer=args.viewer,
                  renders=sc.renders, scenario=sc.name, series=sc.series)
    progress = _Progress()
    options = RunOptions(progress=progress, video=args.video, viewer=args.viewer)
    sink: list[Any] = []
    report = run_scenario(args.name, params, options, outcome_sink=sink)
    progress.done()
    print_summary(report)
    out = sink[0]
    if args.report:
        from forceskills.provenance import software

        # the code and packages that produced it (a stored report's numbers may not come back otherwise)
        Path(args.report).write_text(report_json({**report, "software": software()}))
        print(f"  report written to {args.report}")
    if args.log:
        import numpy as np

        trace = json.dumps(strict(report["trace"]), allow_nan=False)
        with open(args.log, "wb") as fh:  # to a file: numpy would add ".npz" to a name ending in ".NPZ"
            np.savez_compressed(fh, trace=trace, **out.series)
        print(f"  time series written to {args.log} ({', '.join(k for k in out.series)})")
    if args.plot:
        from forceskills.analysis.plots import plot_run

        plot = out.extra.get("_plot")
        if callable(plot):
            plot(args.plot, report, out)
        else:
            plot_run(args.plot, report, out.series, out.lines)
        print(f"  plot written to {args.plot}")
    if report.get("video"):
        print(f"  video: {report['video']}")
    return 0 if report["success"] else 1


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from forceskills.scenarios.registry import SCENARIOS, _load_all

    _load_all()
    for name in sorted(SCENARIOS):
        sc = SCENARIOS[name]
        print(f"{name}: {sc.description}")
        for p in sc.params:
            print(f"    {p.describe()}")
        print()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("run", help="run a scenario and print its summary (exit 0 pass, 1 fail, 2 bad input)")
    r.add_argument("name", help="scenario name (see `forceskills scenarios`)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="set a scenario parameter")
    r.add_argument("--report", metavar="FILE.json", help="write the JSON report (strict JSON: NaN is null)")
    r.add_argument("--plot", metavar="FILE.png", help="draw the run's time series with the state bands")
    r.add_argument("--log", metavar="FILE.npz", help="save the time series")
    r.add_argument("--video", metavar="FILE.mp4",
                   help="render the run offscreen (MuJoCo scenarios; needs forceskills[video] and MUJOCO_GL=egl "
                        "or osmesa without a display)")
    r.add_argument("--viewer", action="store_true", help="open MuJoCo's viewer (MuJoCo scenarios, needs a display)")
    r.set_defaults(func=_cmd_run)
    s = sub.add_parser("scenarios", help="list every scenario with its keys, units and defaults")
    s.set_defaults(func=_cmd_scenarios)
