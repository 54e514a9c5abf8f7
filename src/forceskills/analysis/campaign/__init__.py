"""``forceskills campaign``: robustness campaigns over a scenario's parameters.

A campaign runs one registered scenario (see
:mod:`forceskills.scenarios.registry`) over

* a **grid**: the cartesian product of ``--grid KEY=v1,v2,...`` (each
  combination is a *cell*, cells are numbered in row-major order of the
  grid keys as given);
* **trials**: ``--trials N`` trials per cell, whose ``seed`` parameter (when
  the scenario has one) and random draws are derived from ``--seed`` and
  the trial index (and the cell with ``--seeds per-cell``);
* **random keys**: ``--random KEY=lo:hi`` drawn uniformly once per trial;
* **fixed keys**: ``--set KEY=VALUE``.

Modules, one concern each:

* :mod:`.spec`: the definition and its expansion into trials (the seeds);
* :mod:`.records`: a trial's record, the trial function the workers call;
* :mod:`.runner`: the :class:`TrialRunner` protocol and the in-process runner;
  :mod:`.local_pool` (worker processes) and :mod:`.ray_pool` (Ray tasks),
  both with the per-trial timeout;
* :mod:`.run`: the campaign loop (saving, resume, Ctrl-C);
* :mod:`.stats`, :mod:`.aggregate`: per-cell statistics, success intervals;
* :mod:`.paired`: two arms of one campaign compared trial by trial (``tools/paired_compare.py``);
* :mod:`.report`, :mod:`.jsonio`: the report and its strict JSON;
* :mod:`.table`, :mod:`.success_map`: the table and the map;
* :mod:`.progress`, :mod:`.cli`, :mod:`.paths` (output paths checked before the run),
  :mod:`.throughput` (the ``bench`` extra).
"""

from forceskills.analysis.campaign.aggregate import aggregate
from forceskills.analysis.campaign.cli import register, resume_command
from forceskills.analysis.campaign.local_pool import LocalPool
from forceskills.analysis.campaign.progress import Progress
from forceskills.analysis.campaign.ray_pool import RayPool
from forceskills.analysis.campaign.records import TrialFailure, failed_trial, run_trial
from forceskills.analysis.campaign.report import build_report, check_resume, load_report
from forceskills.analysis.campaign.run import CampaignResult, make_runner, run_campaign
from forceskills.analysis.campaign.runner import (
    DEFAULT_TRIAL_TIMEOUT_S,
    CampaignError,
    InlineRunner,
    TrialRunner,
)
from forceskills.analysis.campaign.spec import CampaignSpec, Seeding, TrialSpec, parse_campaign
from forceskills.analysis.campaign.stats import wilson_interval
from forceskills.analysis.campaign.table import format_table

__all__ = [
    "DEFAULT_TRIAL_TIMEOUT_S",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "InlineRunner",
    "LocalPool",
    "Progress",
    "RayPool",
    "Seeding",
    "TrialFailure",
    "TrialRunner",
    "TrialSpec",
    "aggregate",
    "build_report",
    "check_resume",
    "failed_trial",
    "format_table",
    "load_report",
    "make_runner",
    "parse_campaign",
    "register",
    "resume_command",
    "run_campaign",
    "run_trial",
    "wilson_interval",
]
