"""``forceskills campaign``: the command line of the campaign runner."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from forceskills.analysis.campaign.paths import check_report_path
from forceskills.analysis.campaign.ray_pool import import_ray
from forceskills.analysis.campaign.report import check_resume, load_report
from forceskills.analysis.campaign.run import check_trial_timeout, run_campaign
from forceskills.analysis.campaign.runner import DEFAULT_TRIAL_TIMEOUT_S
from forceskills.analysis.campaign.spec import CampaignSpec, Seeding, check_cells, parse_campaign
from forceskills.analysis.campaign.table import DEFAULT_TARGET, format_table
from forceskills.errors import ConfigError


def check_target(target: float) -> None:
    if not 0.0 < target <= 1.0:
        raise ConfigError(f"--success-target is a proportion in (0, 1], got {target}")


def resume_command(spec: CampaignSpec, report_path: str | Path, backend: str, workers: int | None,
                   address: str | None, trial_timeout_s: float | None = DEFAULT_TRIAL_TIMEOUT_S) -> str:
    """The command line that continues this campaign from its report."""
    parts = ["forceskills", "campaign", spec.scenario]
    for k, vals in spec.grid.items():
        parts += ["--grid", f"{k}={','.join(_arg(v) for v in vals)}"]
    for k, (lo, hi) in spec.random.items():
        parts += ["--random", f"{k}={_arg(lo)}:{_arg(hi)}"]
    for k, v in spec.fixed.items():
        parts += ["--set", f"{k}={_arg(v)}"]
    parts += ["--trials", str(spec.trials), "--seed", str(spec.seed)]
    if Seeding(spec.seeding) is not Seeding.COMMON:
        parts += ["--seeds", Seeding(spec.seeding).value]
    if backend != "local":
        parts += ["--backend", backend]
    if address:
        parts += ["--address", address]
    if workers:
        parts += ["--workers", str(workers)]
    if trial_timeout_s is not None and trial_timeout_s != DEFAULT_TRIAL_TIMEOUT_S:
        parts += ["--trial-timeout", _arg(float(trial_timeout_s))]
    parts += ["--report", str(report_path), "--resume", str(report_path)]
    return " ".join(shlex.quote(p) for p in parts)


def _arg(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def _params(scenario: str) -> Sequence[Any]:
    from forceskills.scenarios.registry import get_scenario

    return get_scenario(scenario).params


def _cmd_campaign(args: argparse.Namespace) -> int:
    spec = parse_campaign(args.scenario, args.grid or [], args.random or [], args.trials, args.seed,
                          args.set or [], args.seeds)
    if args.backend == "ray":
        import_ray()  # a clear error before anything runs
    if args.address and args.backend != "ray":
        raise ConfigError("--address is only for --backend ray")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    if args.save_every < 1:
        raise ConfigError(f"--save-every must be at least 1, got {args.save_every}")
    check_trial_timeout(args.trial_timeout)
    check_target(args.success_target)
    if args.plot:
        from forceskills.analysis.campaign.success_map import check_plot_args

        check_plot_args(spec, args.plot, args.plot_axes)
    resume = load_report(args.resume) if args.resume else None
    if resume is not None:
        check_resume(spec, resume)  # fail before anything runs
    report_path = Path(args.report or args.resume or f"campaign-{spec.scenario}.json")
    check_report_path(report_path, "--report", None if args.report else "--resume" if args.resume else None)
    check_cells(spec, spec.expand())  # the programs, before the first line of the campaign
    n = len(spec.cells()) * spec.trials
    if spec.trials > 1 and not spec.random:
        why = (f"scenario '{spec.scenario}' has no seed key" if "seed" not in {p.key for p in _params(spec.scenario)}
               else "seed is set by --set" if "seed" in spec.fixed else "seed is a --grid key" if "seed" in spec.grid
               else None)
        if why is not None:  # the trials of a cell differ only by their seed
            print(f"note: {why}: the {spec.trials} trials of a cell are repeats", file=sys.stderr)
    print(f"campaign {spec.scenario}: {len(spec.cells())} cells x {spec.trials} trials = {n} trials, "
          f"backend {args.backend}, trial timeout {args.trial_timeout:g} s"
          + (f", resuming from {args.resume}" if resume is not None else ""), file=sys.stderr)
    result = run_campaign(spec, backend=args.backend, workers=args.workers, address=args.address,
                          report_path=report_path, resume=resume, progress=sys.stderr,
                          save_every=args.save_every, trial_timeout_s=args.trial_timeout, cells_checked=True)
    rep = result.report
    print(format_table(rep, args.success_target))
    errors = [t for t in rep["trials"] if "error" in t]
    if errors:
        print(f"{len(errors)} trial(s) without a report; first: cell {errors[0]['cell']} trial "
              f"{errors[0]['trial']}: {errors[0]['error']}")
    print(f"report written to {report_path} ({len(rep['trials'])}/{n} trials, {result.ran} run now "
          f"in {result.wall_s:.1f} s)")
    if args.plot and rep["trials"]:
        from forceskills.analysis.campaign.success_map import plot_success_map

        info = plot_success_map(rep, args.plot, axes=args.plot_axes, target=args.success_target)
        shown = f"{info['y']} against {info['x']}" if info["y"] else f"success along {info['x']}"  # one grid key
        print(f"plot written to {args.plot} ({len(info['panels'])} panel(s): {shown})")
    if result.interrupted:
        print(f"interrupted: {len(rep['trials'])}/{n} trials kept in {report_path}; resume with:\n  "
              + resume_command(spec, report_path, args.backend, args.workers, args.address, args.trial_timeout),
              file=sys.stderr)
        return 130
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``forceskills campaign`` to the CLI."""
    c = sub.add_parser(
        "campaign",
        help="run a scenario over a parameter grid / random samples in parallel and aggregate success maps",
        description="Run SCENARIO over the cartesian product of the --grid values (cells), --trials times per "
                    "cell, with --random keys sampled per trial; aggregate per cell with 95 % confidence "
                    "intervals. See docs/campaigns.md.")
    c.add_argument("scenario", help="scenario name (see `forceskills scenarios`)")
    c.add_argument("--grid", action="append", metavar="KEY=v1,v2,...", help="a grid key and its values")
    c.add_argument("--random", action="append", metavar="KEY=lo:hi", help="a key drawn uniformly per trial")
    c.add_argument("--trials", type=int, default=1, metavar="N", help="trials per cell (default 1)")
    c.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed (default 0)")
    c.add_argument("--seeds", choices=[s.value for s in Seeding], default=Seeding.COMMON.value,
                   help="trial seeds and random draws from (--seed, trial) shared by every cell (common, the "
                        "default) or from (--seed, trial, cell) (per-cell)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", help="fix a scenario parameter")
    c.add_argument("--workers", type=int, metavar="N", help="parallel workers (default: the number of cores)")
    c.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool (default) or Ray tasks (needs forceskills[cluster])")
    c.add_argument("--address", metavar="ADDR", help="Ray cluster address (default: start a local instance)")
    c.add_argument("--trial-timeout", type=float, default=DEFAULT_TRIAL_TIMEOUT_S, metavar="S",
                   help=f"kill a trial with no result after S seconds of wall time and record it as failed "
                        f"(timeout); default {DEFAULT_TRIAL_TIMEOUT_S:g}")
    c.add_argument("--report", metavar="FILE.json",
                   help="the report (default: the --resume file, else campaign-SCENARIO.json)")
    c.add_argument("--plot", metavar="FILE.png", help="draw the success map (needs matplotlib)")
    c.add_argument("--plot-axes", metavar="X,Y[,PANEL]",
                   help="grid keys of the map (default: x_offset_mm,phi_offset_deg if present, else the first "
                        "two grid keys; panels: program, else the third grid key)")
    c.add_argument("--success-target", type=float, default=DEFAULT_TARGET, metavar="P",
                   help=f"the success rate the table and the map compare each cell's 95%% interval with "
                        f"(default {DEFAULT_TARGET:g})")
    c.add_argument("--resume", metavar="FILE.json", help="continue the campaign of this report")
    c.add_argument("--save-every", type=int, default=5, metavar="N",
                   help="write the report every N finished trials (default 5; also every 10 s)")
    c.set_defaults(func=_cmd_campaign)
