"""Compare scenario reports before and after a change ("refactors keep the numbers").

    python tools/compare_reports.py BEFORE.json AFTER.json [--rtol 1e-6]

Compares success, the state timeline (state, reason and time of every
entry) and every metric (numbers to ``--rtol`` relative, 1e-12 absolute;
anything else for equality). Wall-clock figures (real-time factor, cycle
times, wall time, the cell's timing) are not compared. Exit 0 when the
reports agree, 1 with one line per difference otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

#: metrics and report keys that measure the machine, not the run
WALL_CLOCK = {"real_time_factor", "wall_time_s", "cell_timing", "controller", "video", "snapshots",
              # what produced the report (commit, versions): it differs between a before and an after
              "software"}


def _num_equal(a: float, b: float, rtol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= 1e-12 + rtol * max(abs(a), abs(b))


def diff(a: Any, b: Any, path: str, rtol: float, out: list[str]) -> None:
    if isinstance(a, bool) or isinstance(b, bool):
        if a != b:
            out.append(f"{path}: {a!r} -> {b!r}")
        return
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if not _num_equal(float(a), float(b), rtol):
            out.append(f"{path}: {a!r} -> {b!r}")
        return
    if a is None and b is None:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in WALL_CLOCK:
                continue
            if k not in a:
                out.append(f"{path}.{k}: (absent) -> {b[k]!r}")
            elif k not in b:
                out.append(f"{path}.{k}: {a[k]!r} -> (absent)")
            else:
                diff(a[k], b[k], f"{path}.{k}", rtol, out)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} entries -> {len(b)} entries")
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", rtol, out)
        return
    if a != b:
        out.append(f"{path}: {a!r} -> {b!r}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--rtol", type=float, default=1e-6)
    a = p.parse_args(argv)
    with open(a.before) as f:
        before = json.load(f)
    with open(a.after) as f:
        after = json.load(f)
    out: list[str] = []
    for key in ("success", "trace", "metrics"):
        diff(before.get(key), after.get(key), key, a.rtol, out)
    for line in out:
        print(line)
    print(f"{a.before} vs {a.after}: {'same' if not out else f'{len(out)} differences'}")
    return 0 if not out else 1


if __name__ == "__main__":
    sys.exit(main())
