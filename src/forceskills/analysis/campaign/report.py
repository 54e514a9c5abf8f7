"""The campaign report: building it, reading it back, and checking that a resumed run continues it.

``{"format", "scenario", "campaign", "statistics", "aggregate", "trials",
"interrupted", "complete"}`` (``docs/campaigns.md`` has every field).
Format 2 added the success intervals, the failure kinds and the seeding
mode to format 1; a format-1 report is still resumed (its trials are the
same).
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from forceskills.analysis.campaign.aggregate import aggregate
from forceskills.analysis.campaign.jsonio import jsonable
from forceskills.analysis.campaign.paths import is_gzipped_name
from forceskills.analysis.campaign.spec import CampaignSpec, spec_from_report
from forceskills.analysis.campaign.stats import CONFIDENCE
from forceskills.errors import ConfigError

#: report format version
FORMAT = 2
#: report formats :func:`check_resume` continues
RESUMABLE_FORMATS = (1, 2)


def now_iso() -> str:
    """The local time with its offset, to the second."""
    return datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")


def build_report(spec: CampaignSpec, trials: Sequence[dict[str, Any]], meta: dict[str, Any],
                 interrupted: bool) -> dict[str, Any]:
    """The campaign report.

    ``campaign`` holds the definition (grid, random, trials, seed, seeding,
    set) and the run's ``meta`` (backend, workers, trial timeout, started,
    finished, ...).
    """
    ordered = sorted(trials, key=lambda t: (int(t["cell"]), int(t["trial"])))
    n_total = len(spec.cells()) * spec.trials
    return {
        "format": FORMAT,
        "scenario": spec.scenario,
        "campaign": {**spec.definition(), "cells": len(spec.cells()), "total_trials": n_total, **meta},
        "statistics": {"success_interval": "wilson", "confidence": CONFIDENCE,
                       "spread": "sample standard deviation"},
        "aggregate": aggregate(spec, ordered),
        "trials": ordered,
        "interrupted": bool(interrupted),
        "complete": len(ordered) >= n_total,
    }


def load_report(path: str | Path, option: str = "--resume") -> dict[str, Any]:
    """Read a campaign report, gzipped when its name ends in ``.gz`` (the reports kept in
    ``docs/campaigns/``); ConfigError, naming ``option``, if missing, not JSON or not a report."""
    p = Path(path)
    try:
        raw = p.read_bytes()
        report = json.loads(gzip.decompress(raw) if is_gzipped_name(p) else raw)
    except FileNotFoundError:
        raise ConfigError(f"{option}: cannot read {p}: no such file") from None
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"{option}: cannot read {p}: {exc}") from None
    if not isinstance(report, dict) or "campaign" not in report or "trials" not in report:
        raise ConfigError(f"{option}: {p} is not a campaign report")
    return report


def _ordered(v: Any) -> Any:
    return list(v.items()) if isinstance(v, dict) else v


def check_resume(spec: CampaignSpec, report: dict[str, Any]) -> list[dict[str, Any]]:
    """The old report's finished trials, after checking it is the same campaign.

    Same scenario, same definition (grid keys in the same order with the same
    values, random ranges, trials, seed, seeding, fixed keys), and every old
    trial's parameters equal to the ones the definition gives it: a resumed
    campaign runs the missing trials with exactly the seeds a single run
    would have given them.
    """
    if report.get("format", 1) not in RESUMABLE_FORMATS:
        raise ConfigError(f"--resume: report format {report.get('format')} is not one this version reads "
                          f"({', '.join(map(str, RESUMABLE_FORMATS))})")
    if report.get("scenario") != spec.scenario:
        raise ConfigError(f"--resume: the report is for scenario '{report.get('scenario')}', "
                          f"not '{spec.scenario}'")
    old = spec_from_report(report)
    mine = json.loads(json.dumps(jsonable(spec.definition())))
    theirs = json.loads(json.dumps(jsonable(old.definition())))
    diff = [k for k in mine if _ordered(mine[k]) != _ordered(theirs[k])]
    if diff:
        raise ConfigError(f"--resume: the report is a different campaign (differs in: {', '.join(diff)}); "
                          f"report: {json.dumps(theirs)}")
    expected = {(s.cell, s.trial): s.params for s in spec.expand()}
    kept: dict[tuple[int, int], dict[str, Any]] = {}
    for t in report["trials"]:
        try:
            key = (int(t["cell"]), int(t["trial"]))
        except (KeyError, TypeError, ValueError):
            raise ConfigError("--resume: a trial without its cell and trial index") from None
        if key not in expected:
            raise ConfigError(f"--resume: trial {key} is not part of this campaign")
        params = t.get("params") or {}
        want = json.loads(json.dumps(jsonable(expected[key])))
        bad = [k for k, v in want.items() if params.get(k) != v]
        if bad:
            raise ConfigError(f"--resume: trial (cell {key[0]}, trial {key[1]}) ran with other values of "
                              f"{', '.join(bad)}")
        kept.setdefault(key, t)
    return list(kept.values())
