"""The command line when the system refuses its output: one line, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("argv", [["scenarios"], ["check", "examples/pipette.task"]])
def test_a_full_standard_output_is_one_line(argv: list[str]) -> None:
    """Before, writing to a full stdout ended in an OSError traceback."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "forceskills.cli", *argv], stdout=full, stderr=subprocess.PIPE,
                              text=True, cwd=root, timeout=60)
    assert done.returncode == 2
    assert done.stderr == "forceskills: error: cannot write: No space left on device\n"
