"""``forceskills run NAME`` and ``forceskills scenarios``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from forceskills.errors import ConfigError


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
          f"max {cu['max']:.0f} us, qp failures {c['qp_failures']}")
    print(f"  simulated {report['sim_time_s']:.3f} s in {report['wall_time_s']:.2f} s wall")


def _cmd_run(args: argparse.Namespace) -> int:
    from forceskills.scenarios.registry import get_scenario, parse_sets, run_scenario

    sc = get_scenario(args.name)
    params = parse_sets(sc, args.set or [])
    if args.report:
        parent = Path(args.report).resolve().parent
        if not parent.is_dir():
            raise ConfigError(f"--report: directory {parent} does not exist")
    report = run_scenario(args.name, params)
    print_summary(report)
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=2, default=float))
        print(f"  report written to {args.report}")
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
    r.add_argument("--report", metavar="FILE.json", help="write the JSON report")
    r.set_defaults(func=_cmd_run)
    s = sub.add_parser("scenarios", help="list every scenario with its keys, units and defaults")
    s.set_defaults(func=_cmd_scenarios)
