"""Sliding along a workspace-box wall from random start poses, as a measurement.

The YuMi right arm starts at a random pose near the box scenarios' start (x, y
within ±5 cm, φ, θ within ±0.3 rad, ψ within ±0.5 rad), a z wall 10 mm below;
z is sent to the wall and held there (1 s), then x or y (drawn) is sent 10 cm
along it at 0.1 m/s for 1 s. Per pose and per stage 1 (the priority levels, the
paper's single QP) it records how far the motion got (mm), how far z rose off
the wall while sliding (the bend, mm), how far the motion ran back from where
it started (mm), how far the held horizontal axis drifted (mm), whether z went
below the wall, and the smallest |q6| on the way (the wrist singularity is
q6 = 0). With ``--hold-z`` z is held where it is (P without a target, the held
level) before the slide, instead of staying commanded at the wall (the motion
level). Prints a table row per pose and a summary with Wilson 95 % intervals::

    python tools/wall_slide.py N [SEED] [--hold-z]     (from the repository's root; SEED 0)

A pose "slides" when the motion got 80 mm of the 100 in 1 s (the single QP gets
94-96 mm where it is not slowed).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from forceskills.errors import TaskError
from forceskills.robots import load_robot
from forceskills.robots.ik import solve_task_ik
from forceskills.scenarios.controller_scenarios import _Q_GUESS, COMPONENTS, START_POSE
from forceskills.tasks.pose import PoseTask

sys.path.insert(0, "tests/control")
from test_priorities import wall_slide  # noqa: E402  (the tests' slide: one definition of it)

SLIDES_MM = 80.0


def slide(pose: np.ndarray, axis: int, sign: float, priorities: bool, hold_z: bool = False
          ) -> tuple[float, float, float, float, float, float]:
    """(moved mm, bend mm, least height above the wall mm, least |q6| rad, ran back mm, held axis's
    drift mm) of one slide."""
    r = wall_slide(pose, axis, sign, priorities, hold_z)
    return r.moved, r.rise, r.above, r.q6, r.back, r.drift


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, c - h), min(1.0, c + h)


def main() -> int:
    args = [a for a in sys.argv[1:] if a != "--hold-z"]
    hold_z = len(args) < len(sys.argv) - 1
    if len(args) not in (1, 2) or not all(a.isdigit() for a in args):
        print("usage: python tools/wall_slide.py N [SEED] [--hold-z]", file=sys.stderr)
        return 2
    n = int(args[0])
    rng = np.random.default_rng(int(args[1]) if len(args) == 2 else 0)
    stats: dict[bool, list[tuple[float, float, float, float, float, float]]] = {True: [], False: []}
    skipped = 0
    print("pose (x y z phi theta psi)             axis  | levels: moved bend min|q6| back drift"
          " | single QP: moved bend min|q6| back drift")
    for _ in range(n):
        pose = START_POSE.copy()
        pose[:2] += rng.uniform(-0.05, 0.05, 2)
        pose[3:5] += rng.uniform(-0.3, 0.3, 2)
        pose[5] += rng.uniform(-0.5, 0.5)
        axis = int(rng.integers(0, 2))
        sign = float(rng.choice([-1.0, 1.0]))
        row = []
        try:
            solve_task_ik(PoseTask(load_robot("yumi", joints="right"), "tcp_right", None, COMPONENTS), pose, _Q_GUESS)
        except TaskError:  # no start there: drawn, not run (the count says how many)
            skipped += 1
            print(f"{np.array2string(pose, precision=3, suppress_small=True):38s} no IK solution: skipped")
            continue
        for prio in (True, False):
            r = slide(pose, axis, sign, prio, hold_z)
            stats[prio].append(r)
            row.append(f"{r[0]:6.1f} {r[1]:6.3f} {r[3]:5.3f} {r[4]:6.2f} {r[5]:6.3f}")
        print(f"{np.array2string(pose, precision=3, suppress_small=True):38s} {'+-'[sign < 0]}{'xy'[axis]}"
              f"    | {row[0]} | {row[1]}", flush=True)
    n -= skipped
    print(f"{skipped} drawn starts without an IK solution skipped")
    for prio in (True, False):
        s = np.array(stats[prio])
        k = int(np.sum(s[:, 0] >= SLIDES_MM))
        lo, hi = wilson(k, n)
        below = int(np.sum(s[:, 2] < 0.0))
        ran = int(np.sum(s[:, 4] > 1.0))
        print(f"{'levels   ' if prio else 'single QP'}: {k}/{n} slide (95 % CI {100 * lo:.0f}-{100 * hi:.0f} %), "
              f"median moved {np.median(s[:, 0]):.1f} mm, largest bend {s[:, 1].max():.3f} mm, "
              f"{ran} ran back > 1 mm (largest {s[:, 4].max():.1f} mm), largest held drift {s[:, 5].max():.3f} mm, "
              f"below the wall {below}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
