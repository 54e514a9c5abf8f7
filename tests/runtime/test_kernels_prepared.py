"""No compiled kernel compiles (or loads from numba's cache) inside a program's loop.

A kernel's first call costs 2-10 ms from the cache and up to a second without one: on a robot, a
missed period (before this test's fix the insertion through the fake EGM controller lost its link in
its first cycles in 22 of 22 runs on a warm cache and 3 of 3 on a cold one: docs/realtime.md). Each case runs in a
fresh interpreter: in this one, kernels some earlier test compiled would hide one that is prepared
too late. No timing is asserted; the count is ``controller.kernels_compiled_in_loop``.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.mujoco

_RUN = """
import json, sys
if sys.argv[3] == "unprepared":  # the check's own check: without the objects' preparation the loop compiles
    import forceskills.compiled as c
    c.prepare = lambda kernel, *args: None
from forceskills.scenarios import run_scenario
report = run_scenario(sys.argv[1], json.loads(sys.argv[2]))
print(json.dumps(report["controller"].get("kernels_compiled_in_loop")))
"""

SHORT = {"max_time_s": 0.3}
CASES = {
    "yumi-insertion": ("peg-in-hole", SHORT),
    "yumi-cap": ("cap-rotation", SHORT),
    "yumi-pipette": ("pipette", SHORT),
    "yumi-nan-sample": ("fault-injection", {"fault_start_s": 0.1, "fault_cycles": 3, "max_time_s": 0.4}),
    "yumi-wrench-dropout": ("fault-injection", {"fault": "wrench_dropout", "fault_start_s": 0.1, "fault_cycles": 5,
                                                "max_time_s": 0.4}),
    "panda": ("peg-in-hole", {"robot": "panda", **SHORT}),
    "egm-fake": ("peg-in-hole", {"robot": "egm-fake", "egm_clock": "lockstep", **SHORT}),
    "franky-sim": ("peg-in-hole", {"robot": "franky-sim", **SHORT}),
}


def _compiled_in_loop(scenario: str, params: dict, mode: str = "prepared") -> int | None:
    out = subprocess.run([sys.executable, "-c", _RUN, scenario, json.dumps(params), mode],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("case", sorted(CASES))
def test_nothing_compiles_inside_the_loop(case: str) -> None:
    scenario, params = CASES[case]
    if case == "egm-fake":
        pytest.importorskip("google.protobuf")
    if case == "franky-sim":
        pytest.importorskip("pylibfranka")
        pytest.importorskip("franky_sim")
    assert _compiled_in_loop(scenario, params) == 0


def test_the_count_sees_kernels_that_were_not_prepared() -> None:
    """Without the set-up's preparation the same run compiles the safety checks', the observer's and the
    servo's kernels in its first cycle: the count is not zero by construction."""
    assert _compiled_in_loop("peg-in-hole", SHORT, "unprepared") >= 10
