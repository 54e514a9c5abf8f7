"""``forceskills egm-fake``: run the fake YuMi controller (also ``python -m forceskills.drivers.abb_egm.cli``)."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys

from forceskills.errors import ConfigError


def _span(text: str) -> tuple[int, int]:
    try:
        a, n = text.split(":")
        return int(a), int(n)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST_TICK:TICKS, got '{text}'") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    from forceskills.drivers.abb_egm.config import DEFAULT_PORTS, ROBOT_PERIOD

    g = p.add_argument_group("link")
    g.add_argument("--host", default="127.0.0.1", help="the PC's address (default 127.0.0.1)")
    g.add_argument("--ports", type=int, nargs=2, default=list(DEFAULT_PORTS), metavar=("LEFT", "RIGHT"),
                   help="the PC's EGM ports of the left and right arm (default %(default)s)")
    g.add_argument("--torque-port", type=int, default=None, help="send the torque stream to this port")
    g.add_argument("--side-port", type=int, default=None,
                   help="serve grippers and poses on this port (0: any; the port is printed)")
    g.add_argument("--torque-clock-offset-us", type=int, default=0,
                   help="torque stamps = feedback time + this (0: stamped with the EGM clock)")
    pl = p.add_argument_group("plant")
    pl.add_argument("--plant", choices=("kinematic", "pipette"), default="kinematic",
                    help="what the fake moves: a kinematic YuMi, or the MuJoCo pipette cell (its grippers and "
                         "look-and-move on the side channel; default kinematic)")
    pl.add_argument("--phase", choices=("insertion", "cap", "full", "bare"), default="full",
                    help="the pipette cell's phase (its scene and start, default full)")
    pl.add_argument("--cell", action="append", default=[], metavar="KEY=VALUE",
                    help="a pipette cell parameter (the --set keys of the pipette scenarios; repeatable)")
    pl.add_argument("--truth", default=None, metavar="FILE.npz",
                    help="write the pipette cell's truth at the end (per-tick true wrench and spring force, the "
                         "parts' final poses)")
    r = p.add_argument_group("robot")
    r.add_argument("--mode", choices=("law", "transparent"), default="law",
                   help="robot-side law with lag and low-pass, or none (default law)")
    r.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="tick on the wall clock, or after each reply (default realtime)")
    r.add_argument("--period", type=float, default=ROBOT_PERIOD, help="robot cycle, s (default %(default)s)")
    r.add_argument("--gain", type=float, default=25.0, help="position gain k, 1/s")
    r.add_argument("--lag-ticks", type=int, default=3)
    r.add_argument("--lowpass-hz", type=float, default=20.0)
    r.add_argument("--max-speed-deviation", type=float, default=60.0, help="deg/s (\\MaxSpeedDeviation)")
    r.add_argument("--cond-time", type=float, default=1.0e6, help="convergence trap, s (\\CondTime)")
    r.add_argument("--comm-timeout", type=float, default=1.0, help="s (\\CommTimeout)")
    r.add_argument("--lockstep-timeout", type=float, default=2.0,
                   help="lockstep: go on without a reply after this long, s (counted; default %(default)s)")
    r.add_argument("--ticks", type=int, default=None, help="stop after this many ticks")
    r.add_argument("--duration", type=float, default=None, help="stop after this many seconds of robot time")
    r.add_argument("--q0", type=float, nargs=14, default=None, metavar="DEG",
                   help="start joints (deg, 14, left arm first, chain order)")
    f = p.add_argument_group("faults")
    f.add_argument("--seed", type=int, default=0, help="seeds the fault plan and the pipette cell's noise")
    f.add_argument("--loss", type=float, default=0.0, help="drop probability in each direction")
    f.add_argument("--loss-to-pc", type=float, default=None)
    f.add_argument("--loss-to-robot", type=float, default=None)
    f.add_argument("--outage", type=_span, action="append", default=[], metavar="TICK:TICKS",
                   help="the link is down both ways (repeatable)")
    f.add_argument("--burst-to-pc", type=_span, action="append", default=[], metavar="TICK:TICKS")
    f.add_argument("--burst-to-robot", type=_span, action="append", default=[], metavar="TICK:TICKS")
    f.add_argument("--duplicate", type=float, default=0.0)
    f.add_argument("--reorder", type=float, default=0.0)
    f.add_argument("--corrupt", type=float, default=0.0)
    f.add_argument("--delay-ticks", type=int, default=0, help="robot-to-PC transport delay, ticks")
    f.add_argument("--nan-feedback", type=int, action="append", default=[], metavar="TICK")
    f.add_argument("--garbage", type=int, action="append", default=[], metavar="TICK")
    f.add_argument("--restart", type=_span, action="append", default=[], metavar="TICK:SILENT_TICKS")
    f.add_argument("--look-delay-ticks", type=int, default=0, metavar="TICKS",
                   help="answer each named_pose (a look) this many ticks after it came: a camera still looking")
    p.add_argument("--stats", default=None, metavar="FILE", help="write the fake's counters (JSON) at the end")
    p.add_argument("--parent-pid", type=int, default=None, help="stop when this process is gone (a launcher's)")


def build(args: argparse.Namespace):
    """The fake controller described by parsed arguments (a KinematicYuMi plant)."""
    import numpy as np

    from forceskills.drivers.abb_egm.fake import FakeConfig, FakeYuMi, FaultPlan, KinematicYuMi
    from forceskills.output_paths import check_path

    if args.stats:
        check_path("--stats", args.stats, (".json",))
    if args.truth:
        check_path("--truth", args.truth, (".npz",))
    if args.q0 is not None and not all(math.isfinite(v) for v in args.q0):
        raise ConfigError(f"--q0 must be finite, got {args.q0}")
    loss_pc = args.loss if args.loss_to_pc is None else args.loss_to_pc
    loss_robot = args.loss if args.loss_to_robot is None else args.loss_to_robot
    faults = FaultPlan(seed=args.seed, loss_to_pc=loss_pc, loss_to_robot=loss_robot, outages=tuple(args.outage),
                       bursts_to_pc=tuple(args.burst_to_pc), bursts_to_robot=tuple(args.burst_to_robot),
                       duplicate=args.duplicate, reorder=args.reorder, corrupt=args.corrupt,
                       delay_to_pc_ticks=args.delay_ticks, nan_feedback=tuple(args.nan_feedback),
                       garbage=tuple(args.garbage), restarts=tuple(args.restart),
                       look_delay_ticks=args.look_delay_ticks)
    ticks = args.ticks
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        ticks = int(round(args.duration / args.period))
    cfg = FakeConfig(host=args.host, pc_ports=tuple(args.ports), torque_port=args.torque_port,
                     side_port=args.side_port, period=args.period, mode=args.mode, clock=args.clock,
                     gain=args.gain, max_speed_deviation=args.max_speed_deviation, lag_ticks=args.lag_ticks,
                     lowpass_hz=args.lowpass_hz, cond_time_s=args.cond_time, comm_timeout_s=args.comm_timeout,
                     ticks=ticks, torque_clock_offset_us=args.torque_clock_offset_us, faults=faults,
                     lockstep_timeout_s=args.lockstep_timeout, parent_pid=args.parent_pid)
    if args.plant == "pipette":
        if args.q0 is not None:
            raise ConfigError("--q0 is for the kinematic plant: the pipette cell starts where its scene puts it")
        return FakeYuMi(pipette_plant(args.phase, _cell_params(args.cell), args.seed, args.period), cfg)
    if args.cell or args.truth:
        raise ConfigError("--cell and --truth need --plant pipette")
    q0 = None if args.q0 is None else np.radians(args.q0)
    return FakeYuMi(KinematicYuMi(q0, period=args.period), cfg)


def _cell_params(items: list[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--cell expects KEY=VALUE, got '{item}'")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


def pipette_plant(phase: str, params: dict[str, object], seed: int, period: float):
    """The MuJoCo pipette cell at the EGM period as the fake's plant (the scenario's own cell, built by
    ``scenarios.cells.make_pipette_cell``: the same plant as a run without the network)."""
    from forceskills.drivers.abb_egm.fake.mujoco import MujocoYuMi
    from forceskills.scenarios.cells import make_pipette_cell

    return MujocoYuMi(make_pipette_cell(phase, params, seed=seed, period=period))


def _cmd(args: argparse.Namespace) -> int:
    fake = build(args)
    signal.signal(signal.SIGTERM, lambda *_: fake.stop())
    if fake.side_port is not None:
        print(f"egm-fake: side channel on {args.host}:{fake.side_port}", flush=True)
    print(f"egm-fake: sending to {args.host}:{args.ports[0]} (left), :{args.ports[1]} (right), "
          f"{args.mode}, {args.clock}", flush=True)
    try:
        fake.run()
    except KeyboardInterrupt:
        pass
    finally:
        fake.close()
        stats = fake.stats()
        if args.truth and hasattr(fake.plant, "save_truth"):
            fake.plant.save_truth(args.truth)
        close = getattr(fake.plant, "close", None)
        if callable(close):
            close()
        if args.stats:
            try:
                with open(args.stats, "w", encoding="utf-8") as fh:
                    json.dump(stats, fh, indent=1)
            except OSError as exc:  # checked before the run; the disk may still be full
                raise ConfigError(f"--stats: cannot write '{args.stats}': {exc.strerror or exc}") from None
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``egm-fake`` to the ``forceskills`` CLI."""
    p = sub.add_parser("egm-fake", help="run a fake YuMi controller speaking EGM over UDP (for the EGM driver)",
                       description="A fake ABB YuMi controller: both arms' EGM clients, a robot-side law, a "
                                   "kinematic plant, a torque stream, fault injection. See docs/egm.md.")
    add_arguments(p)
    p.set_defaults(func=_cmd)


def main(argv: list[str] | None = None) -> int:
    from forceskills.errors import ForceSkillsError

    p = argparse.ArgumentParser(prog="egm-fake", description="A fake ABB YuMi controller speaking EGM.")
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return _cmd(args)
    except ForceSkillsError as exc:
        print(f"egm-fake: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
