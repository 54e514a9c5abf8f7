"""The shipped insertion program on a Franka FR3 through libfranka: franky-sim on loopback, or a real arm.

    python examples/franka_peg_in_hole.py                      # starts franky-sim, inserts, stops it
    python examples/franka_peg_in_hole.py rate_hz=1000         # the controller at the robot's 1 kHz
    python examples/franka_peg_in_hole.py robot=franka host=172.16.0.2   # a real arm (docs/franka.md)

Needs ``pip install 'forceskills[franka]'``. Prints the program's trace, the
driver's figures (per-tick work of the 1 kHz loop, the controller's work per
period, missed ticks, the lowest control command success rate) and, from
franky-sim, the truth: whether the peg is in, how deep, the peak contact
force. Exit status: 0 inserted (or the program succeeded on a real arm),
1 the program failed, 2 a set-up error (one line).
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

from forceskills.drivers.franka.setup import build_peg_cell, run_program
from forceskills.errors import ConfigError, ForceSkillsError
from forceskills.hal import LinkFailure
from forceskills.skills import load_program

PROGRAM = Path(__file__).resolve().parent / "plunger_insertion.task"


def _params(argv: list[str]) -> dict[str, object]:
    """KEY=VALUE arguments, each value as JSON when it parses (numbers, lists, true/false), else a word."""
    out: dict[str, object] = {"robot": "franky-sim", "host": "auto"}
    given: set[str] = set()
    for a in argv:
        key, eq, val = a.partition("=")
        if not key or not eq:
            raise ConfigError(f"arguments are KEY=VALUE, got '{a}'")
        if key in given:
            raise ConfigError(f"{key} is given twice")
        given.add(key)
        try:
            out[key] = json.loads(val)
        except ValueError:
            out[key] = val
    if out["robot"] == "franka" and out.get("host") == "auto":
        out.pop("host")
    return out


def _on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # as Ctrl-C: the driver is closed on the way out (it brakes the arm)


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        program = load_program(PROGRAM)
        setup = build_peg_cell(_params(argv))  # stops what it started if anything ends it
    except (LinkFailure, ForceSkillsError) as exc:
        print(f"forceskills: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("forceskills: interrupted or terminated during the set-up", file=sys.stderr)
        return 130
    try:
        with setup:  # closing brakes the arm to rest, whatever ends the run
            t0 = time.monotonic()
            result, fault = run_program(program, setup.cell(), max_time_s=30.0)
            wall = time.monotonic() - t0
            truth = setup.truth.truth() if setup.truth is not None else None
            setup.robot.close()
            stats = setup.robot.stats()
    except KeyboardInterrupt:
        print("forceskills: interrupted or terminated (the driver was closed, which brakes the arm)",
              file=sys.stderr)
        return 130
    except (LinkFailure, ForceSkillsError) as exc:  # e.g. the program needs a part this cell lacks
        print(f"forceskills: error: {exc}", file=sys.stderr)
        return 2
    for e in result.trace:
        print(f"  {e['t']:7.3f} s  {e['state']:<10} {e['reason']}")
    print(f"final state: {result.final_state} ({result.cycles} cycles, {result.time:.2f} s robot time, "
          f"{wall:.2f} s wall){'  fault: ' + fault if fault else ''}")
    s = stats.to_dict()
    print("driver:", json.dumps({k: s[k] for k in ("ticks", "missed_ticks", "lowest_success_rate", "late_periods",
                                                    "overdue", "limiter_ticks", "max_state_gap_ticks")}))
    print("  1 kHz tick work (ms):", json.dumps(s["tick_work"]))
    print("  controller work per period (ms):", json.dumps(s["controller_work"]))
    if truth is not None:
        keys = ("inserted", "insertion_depth_mm", "depth_at_release_mm", "peak_force_N", "lateral_offset_mm")
        # strict JSON: a depth not measured (no release) is null, not NaN
        print("franky-sim truth:", json.dumps({k: _finite_or_none(truth[k]) for k in keys}))
        return 0 if truth["inserted"] and result.success else 1
    return 0 if result.success else 1


def _finite_or_none(x: object) -> object:
    return None if isinstance(x, float) and not math.isfinite(x) else x


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
