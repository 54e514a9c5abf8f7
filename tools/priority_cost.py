"""The cost of the priority levels (issue 14): the bench's single-arm and dual-arm controllers with
``priorities`` on and off, interleaved (``forceskills.analysis.bench.run_interleaved``), cycle times
in µs::

    python tools/priority_cost.py [CYCLES]      (default 4000; pin it, e.g. taskset -c 1)
"""

from __future__ import annotations

import sys
from typing import Any, Callable

import forceskills.control.controller as controller
from forceskills.analysis import bench


def _made_with(priorities: bool, make: Callable[[], Any]) -> Any:
    """``make()`` with every controller it builds set to ``priorities``."""
    init = controller.ReactiveForceController.__init__

    def patched(self: Any, *a: Any, **k: Any) -> None:
        k["priorities"] = priorities
        init(self, *a, **k)

    controller.ReactiveForceController.__init__ = patched  # type: ignore[method-assign]
    try:
        return make()
    finally:
        controller.ReactiveForceController.__init__ = init  # type: ignore[method-assign]


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 4000
    made = {(arm, p): _made_with(p, f) for arm, f in (("single_arm", bench.single_arm_bench),
                                                      ("dual_arm", bench.dual_arm_bench)) for p in (True, False)}
    bench.run_interleaved([b for b, _ in made.values()], n)
    for arm in ("single_arm", "dual_arm"):
        on, off = made[(arm, True)][1]()["cycle_us"], made[(arm, False)][1]()["cycle_us"]
        for stat in ("p5", "median"):
            print(f"{arm:<10} {stat:<6} priorities on {on[stat]:6.1f} us, off {off[stat]:6.1f} us: "
                  f"{on[stat] - off[stat]:+5.1f} us ({100 * (on[stat] / off[stat] - 1):+.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
