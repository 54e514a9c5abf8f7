"""The README's lists of scenarios, examples and drivers follow the code."""

from __future__ import annotations

import re
from pathlib import Path

from forceskills.scenarios import registry

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _row(command: str) -> str:
    rows = [line for line in README.splitlines() if line.startswith(f"| `forceskills {command} ")]
    assert len(rows) == 1, f"one row of the commands table for {command!r}"
    return rows[0]


def test_the_run_row_names_every_scenario() -> None:
    registry._load_all()
    named = set(re.findall(r"`([a-z0-9-]+)`", _row("run").split("|")[2]))
    assert named == set(registry.SCENARIOS)


def test_every_example_is_named() -> None:
    examples = {p.name for p in (ROOT / "examples").glob("*.py")} | {
        p.name for p in (ROOT / "examples").glob("*.task")
    }
    assert examples, "examples/ has files"
    missing = sorted(n for n in examples if f"examples/{n}" not in README)
    assert missing == []


def test_every_driver_is_named() -> None:
    drivers = sorted(p.name for p in (ROOT / "src/forceskills/drivers").iterdir()
                     if p.is_dir() and (p / "__init__.py").exists())
    row = next(line for line in README.splitlines() if line.startswith("| `forceskills.drivers`"))
    words = {"abb_egm": "ABB EGM", "franka": "Franka"}
    assert set(drivers) == set(words)
    assert all(words[d] in row for d in drivers)
