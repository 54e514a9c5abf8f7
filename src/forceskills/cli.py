"""The ``forceskills`` command line.

Every subcommand turns a :class:`~forceskills.errors.ForceSkillsError` into a
one-line message and exit code 2; no traceback reaches the user for bad input.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from typing import TYPE_CHECKING, Callable, Sequence

from forceskills.errors import ConfigError, ForceSkillsError

if TYPE_CHECKING:  # pragma: no cover
    from forceskills.robots.model import RobotModel


def _tip_frames(robot: RobotModel) -> list[str]:
    """Body and site frames nothing else hangs from (end-effector candidates)."""
    import pinocchio as pin

    frames = robot.model.frames
    parents = set()
    for f in frames:
        k = f.parentFrame
        while k != 0 and k not in parents:
            parents.add(k)
            k = frames[k].parentFrame
    tips = [f.name for i, f in enumerate(frames) if i not in parents and f.parentJoint != 0
            and f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)]
    return sorted(set(tips))


def _cmd_robots(args: argparse.Namespace) -> int:
    from forceskills.robots import SHIPPED, load_robot
    from forceskills.robots.loader import load_options

    settings: dict[str, str] = {}
    for item in args.set or ():
        if "=" not in item:
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        key, _, value = item.partition("=")
        if key.strip() in settings:  # the last one would win, silently
            raise ConfigError(f"--set {key.strip()} given twice")
        settings[key.strip()] = value
    if settings and not args.robot:
        raise ConfigError("--set applies to one robot: name it (forceskills robots NAME_OR_PATH --set ...)")
    options = load_options(settings)
    names = [args.robot] if args.robot else sorted(SHIPPED)
    for name in names:
        robot = load_robot(name, **options)
        spec = SHIPPED.get(name)
        source = robot.mjcf_path or robot.urdf_path
        kind = "MJCF" if robot.mjcf_path else "URDF"
        print(f"{robot.name}: {spec.description if spec else f'{source} ({kind})'}  ({robot.nq} controlled joints)")
        print(f"  limits: {robot.limit_notes}")
        print(f"  {'joint':<18} {'min (deg)':>10} {'max (deg)':>10} {'v_max (deg/s)':>14} {'a_max (deg/s2)':>15} "
              f"{'tau_max (N m)':>14}")
        prismatic = {n for n in robot.joint_names
                     if robot.model.joints[robot.model.getJointId(n)].shortname().startswith("JointModelP")}
        for i, j in enumerate(robot.joint_names):
            k = 1e3 if j in prismatic else 180.0 / math.pi
            lo, hi = ("unbounded", "unbounded") if robot.unbounded[i] else (
                f"{k * robot.q_min[i]:.1f}", f"{k * robot.q_max[i]:.1f}")
            assert robot.tau_max is not None  # set by RobotModel.__post_init__
            unit = "  (mm, mm/s, mm/s2, N)" if j in prismatic else ""
            print(f"  {j:<18} {lo:>10} {hi:>10} {k * robot.v_max[i]:>14.1f} {k * robot.a_max[i]:>15.1f} "
                  f"{robot.tau_max[i]:>14.4g}{unit}")
        for g in robot.groups.values():
            print(f"  group '{g.name}': {len(g.joint_names)} joints, TCP frame '{g.tcp}'")
        if not any(g.tcp for g in robot.groups.values()):
            print(f"  end-effector candidates (--set ee=FRAME): {', '.join(_tip_frames(robot))}")
        print(f"  frames: {', '.join(robot.frames)}")
        print()
    return 0


Handler = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="forceskills",
        description="Constraint-based force-controlled assembly skills (simulated ABB YuMi, pipette assembly).",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("robots", help="list the shipped robots (or load one, or any MJCF/URDF file) with their "
                       "joints, limits and frames")
    r.add_argument("robot", nargs="?", help="only this robot: a shipped name or an MJCF/URDF path")
    from forceskills.robots.loader import LOAD_KEYS

    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="how to load it: " + "; ".join(f"{k}: {h}" for k, h in LOAD_KEYS.items()))
    r.set_defaults(func=_cmd_robots)
    for register in _REGISTRARS:
        register(sub)
    return p


#: subcommands contributed by other modules: each adds its parser and sets ``func``
_REGISTRARS: list[Callable[[argparse._SubParsersAction], None]] = []


def _load_registrars() -> None:
    if _REGISTRARS:
        return
    from forceskills import subcommands

    _REGISTRARS.extend(subcommands.REGISTRARS)


def _drop_stdout() -> None:
    """Point standard output at /dev/null, so that the interpreter's last flush at exit does not
    fail again (and print its own traceback) on the output that just failed."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout closed or not a file: nothing to flush
        pass


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is (as Ctrl-C is): what runs is closed on the way out (a
    driver brakes the robot, a fake controller stops, a campaign keeps its report)."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    _load_registrars()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args.func(args))
    except ForceSkillsError as exc:
        print(f"forceskills: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into a pager that quit
        _drop_stdout()
        return 0
    except OSError as exc:  # the system refused an output (a full disk; stdout on /dev/full): one line
        _drop_stdout()
        where = f": {exc.filename}" if exc.filename else ""
        print(f"forceskills: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("forceskills: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("forceskills: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
