"""Regenerate the README's figures from one real run of the main job.

    MUJOCO_GL=egl python tools/readme_figures.py [--out docs/img]

Runs ``examples/pipette.task`` on the simulated YuMi (the same cell and
program as ``forceskills run pipette``), saves two frames of the overview
camera (during the insertion and during the cap rotation) and then draws the
run's plot with ``forceskills run pipette --plot``. Prints the summary the
README quotes.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from forceskills.scenarios.assembly_scenarios import _make_cell, _overrides, _program_path
from forceskills.skills.executor import run as run_program
from forceskills.skills.language import load_program

#: (simulated time in s, file name): one frame in each phase
FRAMES = ((1.40, "frame_insertion.png"), (25.0, "frame_cap_rotation.png"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/img", help="output directory (default docs/img)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    p: dict = {}
    program = load_program(_program_path("pipette", p), _overrides("pipette", p))
    cell = _make_cell("pipette", p)
    if not cell.rendering_available():
        print("rendering is not available here (set MUJOCO_GL=egl)", file=sys.stderr)
        return 1
    pending = list(FRAMES)

    def on_cycle(info: object) -> None:
        if pending and cell.time >= pending[0][0]:
            _, name = pending.pop(0)
            cell.render(out / name)
            print(f"frame at t = {cell.time:.2f} s -> {out / name}")

    res = run_program(program, cell, 150.0, on_cycle=on_cycle)
    cell.close()
    print(f"program: {res.final_state}")
    plot = out / "pipette_run.png"
    return subprocess.call([sys.executable, "-m", "forceskills.cli", "run", "pipette", "--plot", str(plot)])


if __name__ == "__main__":
    raise SystemExit(main())
