"""Running a campaign: the loop that feeds a trial runner, saves the report and survives Ctrl-C."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TextIO

from forceskills.analysis.campaign.jsonio import write_json_atomic
from forceskills.analysis.campaign.local_pool import LocalPool
from forceskills.analysis.campaign.progress import Progress
from forceskills.analysis.campaign.ray_pool import RayPool
from forceskills.analysis.campaign.report import build_report, check_resume, now_iso
from forceskills.analysis.campaign.runner import DEFAULT_TRIAL_TIMEOUT_S, InlineRunner, TrialRunner
from forceskills.analysis.campaign.spec import CampaignSpec, check_cells
from forceskills.errors import ConfigError
from forceskills.output_paths import check_writable
from forceskills.provenance import software

#: the backends :func:`make_runner` knows (``inline`` is for tests and debugging, not on the CLI)
BACKENDS = ("local", "ray", "inline")


@dataclass
class CampaignResult:
    """What :func:`run_campaign` returns."""

    report: dict[str, Any]
    interrupted: bool
    ran: int
    wall_s: float


def check_trial_timeout(trial_timeout_s: float | None) -> None:
    """A timeout is positive and finite, or None (no timeout)."""
    if trial_timeout_s is not None and not (0.0 < trial_timeout_s < float("inf")):
        raise ConfigError(f"--trial-timeout must be a positive number of seconds, got {trial_timeout_s}")


def make_runner(spec: CampaignSpec, backend: str, workers: int | None, address: str | None,
                trial_timeout_s: float | None = DEFAULT_TRIAL_TIMEOUT_S) -> TrialRunner:
    """The trial runner for ``backend`` (``local``, ``ray`` or ``inline``)."""
    if backend == "local":
        return LocalPool(spec.scenario, workers or os.cpu_count() or 1, trial_timeout_s)
    if backend == "ray":
        return RayPool(spec.scenario, workers, address, trial_timeout_s)
    if backend == "inline":
        return InlineRunner(spec.scenario)
    raise ConfigError(f"unknown backend '{backend}' (local, ray)")


def run_campaign(spec: CampaignSpec, *, backend: str = "local", workers: int | None = None,
                 address: str | None = None, report_path: str | Path | None = None,
                 resume: dict[str, Any] | None = None, progress: TextIO | None = None,
                 save_every: int = 5, save_interval_s: float = 10.0,
                 trial_timeout_s: float | None = DEFAULT_TRIAL_TIMEOUT_S,
                 runner: TrialRunner | None = None, cells_checked: bool = False) -> CampaignResult:
    """Run (or continue) a campaign; returns its report.

    ``resume`` is an earlier report of the same campaign: its trials are kept
    as they are and skipped. The report is written to ``report_path`` (if
    given) atomically after every ``save_every`` completed trials or
    ``save_interval_s`` seconds, and at the end. A trial with no result
    after ``trial_timeout_s`` is killed and recorded as failed (``None``:
    no limit; the inline backend has none). A KeyboardInterrupt stops
    scheduling, aborts the runner and returns with ``interrupted=True``.
    ``runner`` overrides ``backend`` (tests). ``cells_checked``: the caller ran
    :func:`~forceskills.analysis.campaign.spec.check_cells` on this spec already.
    """
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if backend not in BACKENDS and runner is None:
        raise ConfigError(f"unknown backend '{backend}' (local, ray)")
    if address and backend != "ray":
        raise ConfigError("--address is only for --backend ray")
    check_trial_timeout(trial_timeout_s)
    path = Path(report_path) if report_path else None
    if path is not None:
        check_writable("--report", path)
    all_trials = spec.expand()
    if not cells_checked:
        check_cells(spec, all_trials)
    done: list[dict[str, Any]] = check_resume(spec, resume) if resume is not None else []
    done_keys = {(int(t["cell"]), int(t["trial"])) for t in done}
    todo = deque(s for s in all_trials if (s.cell, s.trial) not in done_keys)
    old_meta = (resume or {}).get("campaign", {})
    n_workers = workers or (os.cpu_count() or 1)
    if backend == "local":
        n_workers = max(1, min(n_workers, len(todo) or 1))
    meta: dict[str, Any] = {"backend": backend, "workers": n_workers, "address": address,
                            "trial_timeout_s": trial_timeout_s, "started": old_meta.get("started") or now_iso(),
                            "finished": None}
    # the code and packages of the run (and of each resume that ran on others: trials of two versions)
    meta["software"] = old_meta.get("software") or software()
    if resume is not None:
        meta["resumed"] = [*old_meta.get("resumed", []), now_iso()]
        if software() != meta["software"]:
            meta["software_resumed"] = [*old_meta.get("software_resumed", []), software()]
    bar = Progress(len(all_trials), done, progress, label=f"{spec.scenario} ")

    def save(interrupted: bool) -> dict[str, Any]:
        rep = build_report(spec, done, meta, interrupted)
        if path is not None:
            write_json_atomic(path, rep)
        return rep

    t0 = time.monotonic()
    ran = 0
    interrupted = False
    restore: Callable[[], object] = lambda: None  # noqa: E731
    rn: TrialRunner | None = runner
    if todo:
        try:
            if rn is None:
                rn = make_runner(spec, backend, workers if backend == "ray" else n_workers, address,
                                 trial_timeout_s)
                if backend == "ray":
                    meta["workers"] = getattr(rn, "workers", n_workers)
            meta["trial_timeout_s"] = getattr(rn, "trial_timeout_s", None)  # the inline runner has none
            bar.t0 = time.monotonic()  # the ETA counts from the first submission, not the startup
            bar.draw(force=True)
            unsaved, last_save = 0, time.monotonic()
            while todo or rn.inflight():
                while todo and rn.inflight() < rn.capacity:
                    rn.submit(todo.popleft())
                for rec in rn.collect(0.5):
                    done.append(rec)
                    ran += 1
                    unsaved += 1
                    bar.update(rec)
                if unsaved and (unsaved >= save_every or time.monotonic() - last_save >= save_interval_s):
                    save(False)
                    unsaved, last_save = 0, time.monotonic()
                if bar.tty:
                    bar.draw()
        except KeyboardInterrupt:
            interrupted = True
            restore = _hold_interrupts()  # a second Ctrl-C here lost the report (before the save below)
            if rn is not None:
                rn.abort()
        except BaseException:
            if rn is not None:
                rn.abort()  # nothing left running, whatever went wrong
            raise
        else:
            rn.close()
        finally:
            bar.finish()
    try:
        meta["finished"] = now_iso()
        report = save(interrupted)
    finally:
        restore()
    return CampaignResult(report, interrupted, ran, time.monotonic() - t0)


def _hold_interrupts() -> Callable[[], None]:
    """Ignore Ctrl-C while an interrupted campaign stops its workers and saves its report; returns the
    function that restores the handler (nothing to do outside the main thread, where Python takes no
    signals)."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)

    def restore() -> None:
        signal.signal(signal.SIGINT, previous)
    return restore
