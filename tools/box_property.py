"""The workspace box's property test as a measurement.

N random walls, targets and start velocities (the strategy of
``tests/control/test_constraints.py``), with the priority levels (``on``) or the
paper's single stage-1 QP (``off``); prints how many starts had infeasible cycles
and how far the TCP crossed a wall (negative: it stopped short)::

    python tools/box_property.py on|off N [SEED]      (from the repository's root; SEED 0)
"""

from __future__ import annotations

import sys

import numpy as np
from hypothesis import HealthCheck, assume, given, seed, settings
from hypothesis import strategies as st

sys.path.insert(0, "tests/control")
import test_constraints as T  # noqa: E402


def main() -> int:
    if len(sys.argv) not in (3, 4) or sys.argv[1] not in ("on", "off") or not sys.argv[2].isdigit():
        print("usage: python tools/box_property.py on|off N [SEED]", file=sys.stderr)
        return 2
    priorities = sys.argv[1] == "on"
    n = int(sys.argv[2])
    out: list[tuple[int, float]] = []
    cases: list[dict[str, object]] = []

    @seed(int(sys.argv[3]) if len(sys.argv) == 4 else 0)
    @settings(max_examples=n, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(axis=st.integers(0, 2), side=st.sampled_from([-1.0, 1.0]), wall=st.floats(0.005, 0.06),
           past=st.floats(-0.05, 0.15), others=st.lists(st.floats(-0.05, 0.05), min_size=2, max_size=2),
           v0=st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7), speed=st.floats(0.05, 0.4))
    def one(axis: int, side: float, wall: float, past: float, others: list[float], v0: list[float],
            speed: float) -> None:
        box, tgt, v, lo, hi, viable = T._box_case(axis, side, wall, past, others, v0)
        assume(viable)
        xs, _, fails = T._run_box(box, tgt, v, 300, speed, priorities=priorities)
        out.append((fails, max(float((xs - hi).max()), float((lo - xs).max()))))
        cases.append(dict(axis=axis, side=side, wall=wall, past=past, others=others, v0=v0, speed=speed))

    one()
    a = np.array(out)
    print(f"priorities {'on' if priorities else 'off'}: {len(a)} starts, {int((a[:, 0] > 0).sum())} with "
          f"infeasible cycles ({int(a[:, 0].sum())} cycles), {int((a[:, 1] > 0).sum())} crossed a wall, "
          f"largest crossing {1e3 * a[:, 1].max():.4f} mm")
    for i in np.flatnonzero(a[:, 0] > 0):
        print(f"  {int(a[i, 0])} infeasible cycles, crossing {1e3 * a[i, 1]:.4f} mm: {cases[i]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
