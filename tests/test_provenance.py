"""A report says what produced it: the package's version and commit, the libraries' versions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import forceskills
from forceskills.provenance import DISTRIBUTIONS, software


def test_software_names_the_versions_that_can_change_the_numbers() -> None:
    s = software()
    assert s["forceskills"] == forceskills.__version__
    assert s["python"].count(".") == 2 and s["mujoco"] and s["pin"] and s["daqp"] and s["numpy"]
    assert set(DISTRIBUTIONS) <= set(s)
    json.dumps(s, allow_nan=False)  # strict JSON as it is


def test_the_commit_is_the_checkout_s_own(tmp_path: Path) -> None:
    src = Path(forceskills.__file__).resolve().parent
    head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True)
    top = subprocess.run(["git", "-C", str(src), "rev-parse", "--show-toplevel"], capture_output=True, text=True)
    ours = head.returncode == 0 and (Path(top.stdout.strip()) / "src" / "forceskills").resolve() == src
    assert software()["commit"] == (head.stdout.strip() if ours else None)


def test_a_run_report_and_a_campaign_report_carry_it(tmp_path: Path) -> None:
    rep, camp = tmp_path / "r.json", tmp_path / "c.json"
    for argv in (["run", "force-bound", "--set", "duration_s=0.1", "--report", str(rep)],
                 ["campaign", "force-bound", "--set", "duration_s=0.1", "--trials", "1", "--workers", "1",
                  "--report", str(camp)]):
        out = subprocess.run([sys.executable, "-m", "forceskills.cli", *argv], capture_output=True, text=True,
                             cwd=tmp_path, timeout=300)
        assert out.returncode in (0, 1), out.stderr  # a pass or a fail: the report is written either way
    def same(a: dict, b: dict) -> bool:  # "modified" can change while the suite runs (an editor saving)
        return {k: v for k, v in a.items() if k != "modified"} == {k: v for k, v in b.items() if k != "modified"}

    run_sw = json.loads(rep.read_text())["software"]
    assert same(run_sw, software()) and run_sw["modified"] in (True, False, None)
    meta = json.loads(camp.read_text())["campaign"]
    assert same(meta["software"], software()) and "software_resumed" not in meta
