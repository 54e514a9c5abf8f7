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

import sys

import numpy as np

from forceskills.analysis.campaign.stats import wilson_interval
from forceskills.errors import TaskError
from forceskills.scenarios.controller_scenarios import START_POSE

sys.path.insert(0, "tests/control")
from test_priorities import WallSlide, wall_slide  # noqa: E402  (the tests' slide: one definition of it)

SLIDES_MM = 80.0


def _row(r: WallSlide) -> str:
    return f"{r.moved:6.1f} {r.rise:6.3f} {r.q6:5.3f} {r.back:6.2f} {r.drift:6.3f}"


def main() -> int:
    args = [a for a in sys.argv[1:] if a != "--hold-z"]
    hold_z = len(args) < len(sys.argv) - 1
    if len(args) not in (1, 2) or not all(a.isdigit() for a in args):
        print("usage: python tools/wall_slide.py N [SEED] [--hold-z]", file=sys.stderr)
        return 2
    n = int(args[0])
    rng = np.random.default_rng(int(args[1]) if len(args) == 2 else 0)
    stats: dict[bool, list[WallSlide]] = {True: [], False: []}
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
        text = f"{np.array2string(pose, precision=3, suppress_small=True):38s}"
        try:
            levels = wall_slide(pose, axis, sign, True, hold_z)
        except TaskError:  # no start there: drawn, not run (the count says how many)
            skipped += 1
            print(f"{text} no IK solution: skipped")
            continue
        single = wall_slide(pose, axis, sign, False, hold_z)
        stats[True].append(levels)
        stats[False].append(single)
        print(f"{text} {'+-'[sign < 0]}{'xy'[axis]}    | {_row(levels)} | {_row(single)}", flush=True)
    n -= skipped
    print(f"{skipped} drawn starts without an IK solution skipped")
    for prio in (True, False):
        s = stats[prio]
        moved = np.array([r.moved for r in s])
        k = int(np.sum(moved >= SLIDES_MM))
        lo, hi = wilson_interval(k, n)
        below = sum(r.above < 0.0 for r in s)
        ran = sum(r.back > 1.0 for r in s)
        print(f"{'levels   ' if prio else 'single QP'}: {k}/{n} slide (95 % CI {100 * lo:.0f}-{100 * hi:.0f} %), "
              f"median moved {np.median(moved):.1f} mm, largest bend {max(r.rise for r in s):.3f} mm, "
              f"{ran} ran back > 1 mm (largest {max(r.back for r in s):.1f} mm), "
              f"largest held drift {max(r.drift for r in s):.3f} mm, below the wall {below}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
