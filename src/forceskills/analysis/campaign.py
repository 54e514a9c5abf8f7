"""``forceskills campaign``: robustness campaigns over a scenario's parameters.

A campaign runs one registered scenario (see
:mod:`forceskills.scenarios.registry`) over

* a **grid**: the cartesian product of ``--grid KEY=v1,v2,...`` (each
  combination is a *cell*, cells are numbered in row-major order of the
  grid keys as given);
* **trials**: ``--trials N`` trials per cell; trial ``t`` of every cell gets
  the same derived ``seed`` parameter (when the scenario has a ``seed`` key)
  and the same samples of the random keys, all derived from ``--seed``
  (common random numbers: cells are compared on the same noise and the same
  random draws);
* **random keys**: ``--random KEY=lo:hi`` draws the key uniformly in
  ``[lo, hi]`` once per trial (integers for integer keys);
* **fixed keys**: ``--set KEY=VALUE``.

Trials run in parallel on a local process pool (spawn start method: every
MuJoCo/Pinocchio object is created inside the worker by
:func:`~forceskills.scenarios.registry.run_scenario`) or as Ray tasks. The
report is JSON (see :func:`build_report` and ``docs/campaigns.md``), written
atomically every few completed trials; Ctrl-C stops scheduling, terminates
the workers, writes the finished trials with ``"interrupted": true`` and
prints the command that resumes the campaign.

This module must not import :mod:`forceskills.analysis.bench` at module level
(``bench`` imports :func:`bench_campaign` from here).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import shlex
import signal
import sys
import tempfile
import time
import traceback
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterable, Protocol, Sequence, TextIO

import numpy as np

from forceskills.errors import ConfigError, ForceSkillsError

#: metric names taken as the time to complete, in order of preference
TIME_METRICS: tuple[str, ...] = ("insertion_time_s", "time_to_complete_s", "completion_time_s",
                                 "assembly_time_s", "time_s")
#: metric names taken as the peak true force, in order of preference
PEAK_FORCE_METRICS: tuple[str, ...] = ("peak_force_N", "force_max_N")
#: metric names a scenario may report its own force-bound violation under
VIOLATION_METRICS: tuple[str, ...] = ("force_bound_violation_N",)
#: parameter names of the force bound (lower, upper)
BOUND_PARAMS: tuple[tuple[str, str], ...] = (("f_min_N", "f_max_N"), ("f_min", "f_max"))
#: report format version
FORMAT = 1


class CampaignError(ForceSkillsError):
    """A campaign that cannot run (its workers cannot start)."""


# ------------------------------------------------------------------ definition
@dataclass(frozen=True)
class TrialSpec:
    """One trial: its cell, its index in the cell, and the parameters it sets."""

    cell: int
    trial: int
    params: dict[str, Any]


@dataclass
class CampaignSpec:
    """What a campaign runs; equal specs expand to the same trials.

    ``grid`` maps keys to their values (order matters: it numbers the cells),
    ``random`` maps keys to ``(lo, hi)``, ``fixed`` holds the ``--set`` keys.
    Values are already parsed by the scenario's :class:`Param`.
    """

    scenario: str
    grid: dict[str, list[Any]] = field(default_factory=dict)
    random: dict[str, tuple[float, float]] = field(default_factory=dict)
    trials: int = 1
    seed: int = 0
    fixed: dict[str, Any] = field(default_factory=dict)

    def definition(self) -> dict[str, Any]:
        """The JSON form stored in the report's ``campaign`` block (and compared on resume)."""
        return {
            "grid": {k: list(v) for k, v in self.grid.items()},
            "random": {k: [lo, hi] for k, (lo, hi) in self.random.items()},
            "trials": self.trials,
            "seed": self.seed,
            "set": dict(self.fixed),
        }

    def cells(self) -> list[dict[str, Any]]:
        """Every grid combination, row-major in the order of the grid keys (one empty cell without a grid)."""
        keys = list(self.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.grid[k] for k in keys))]

    def expand(self) -> list[TrialSpec]:
        """All trials: cells x trials, with the derived seeds and random samples."""
        from forceskills.scenarios.registry import get_scenario

        sc = get_scenario(self.scenario)
        keys = {p.key: p for p in sc.params}
        derive_seed = "seed" in keys and "seed" not in self.grid and "seed" not in self.fixed \
            and "seed" not in self.random
        per_trial: list[dict[str, Any]] = []
        for t in range(self.trials):
            extra: dict[str, Any] = {}
            if self.random:
                rng = np.random.default_rng(np.random.SeedSequence([self.seed, t, 1]))
                for k, (lo, hi) in self.random.items():
                    if keys[k].kind is int:
                        extra[k] = int(rng.integers(int(lo), int(hi), endpoint=True))
                    else:
                        extra[k] = float(rng.uniform(lo, hi))
            if derive_seed:
                seed_hi = int(min(keys["seed"].hi, 2**31 - 1))
                seed_lo = int(max(keys["seed"].lo, 0))
                state = int(np.random.SeedSequence([self.seed, t, 0]).generate_state(1)[0])
                extra["seed"] = seed_lo + state % (seed_hi - seed_lo + 1)
            per_trial.append(extra)
        out: list[TrialSpec] = []
        for c, cell in enumerate(self.cells()):
            for t in range(self.trials):
                out.append(TrialSpec(c, t, {**self.fixed, **cell, **per_trial[t]}))
        return out


def _split_key(item: str, option: str) -> tuple[str, str]:
    if "=" not in item:
        raise ConfigError(f"{option} expects KEY=..., got '{item}'")
    key, _, value = item.partition("=")
    return key.strip(), value.strip()


def parse_campaign(scenario: str, grid: Sequence[str] = (), random: Sequence[str] = (), trials: int = 1,
                   seed: int = 0, sets: Sequence[str] = ()) -> CampaignSpec:
    """Build a :class:`CampaignSpec` from the command-line strings, validating every key and value.

    Raises :class:`ConfigError` for an unknown key (listing the valid ones), a
    value its :class:`Param` rejects, a key given twice, or a bad range.
    """
    from forceskills.scenarios.registry import get_scenario

    sc = get_scenario(scenario)
    if trials < 1:
        raise ConfigError(f"--trials must be at least 1, got {trials}")
    if seed < 0:
        raise ConfigError(f"--seed must be non-negative, got {seed}")
    seen: dict[str, str] = {}

    def claim(key: str, option: str) -> None:
        sc.param(key)  # unknown key -> ConfigError with the valid keys
        if key in seen:
            raise ConfigError(f"key '{key}' given twice ({seen[key]} and {option})")
        seen[key] = option

    g: dict[str, list[Any]] = {}
    for item in grid:
        key, text = _split_key(item, "--grid")
        claim(key, "--grid")
        p = sc.param(key)
        values = [p.parse(v.strip()) for v in text.split(",") if v.strip() != ""]
        if not values:
            raise ConfigError(f"--grid {key}: no values")
        if len(set(map(repr, values))) != len(values):
            raise ConfigError(f"--grid {key}: repeated value")
        g[key] = values
    r: dict[str, tuple[float, float]] = {}
    for item in random:
        key, text = _split_key(item, "--random")
        claim(key, "--random")
        p = sc.param(key)
        if p.kind not in (int, float):
            raise ConfigError(f"--random {key}: only numeric keys can be sampled ({key} is {p.kind.__name__})")
        lo_t, sep, hi_t = text.partition(":")
        if not sep:
            raise ConfigError(f"--random expects KEY=lo:hi, got '{item}'")
        lo, hi = p.parse(lo_t.strip()), p.parse(hi_t.strip())
        if lo > hi:
            raise ConfigError(f"--random {key}: lo {lo} is above hi {hi}")
        r[key] = (lo, hi)
    fixed: dict[str, Any] = {}
    for item in sets:
        key, text = _split_key(item, "--set")
        claim(key, "--set")
        fixed[key] = sc.param(key).parse(text)
    return CampaignSpec(scenario, g, r, trials, seed, fixed)


def spec_from_report(report: dict[str, Any]) -> CampaignSpec:
    """The campaign definition stored in a report."""
    try:
        c = report["campaign"]
        return CampaignSpec(
            scenario=str(report["scenario"]),
            grid={k: list(v) for k, v in c["grid"].items()},
            random={k: (v[0], v[1]) for k, v in c["random"].items()},
            trials=int(c["trials"]), seed=int(c["seed"]), fixed=dict(c["set"]),
        )
    except (KeyError, TypeError, IndexError, AttributeError) as exc:
        raise ConfigError(f"not a campaign report (missing or bad {exc})") from None


# ---------------------------------------------------------------------- trials
def run_trial(scenario: str, cell: int, trial: int, params: dict[str, Any]) -> dict[str, Any]:
    """Run one trial (in a worker); an exception becomes a failed trial with an ``error`` field."""
    from forceskills.scenarios.registry import run_scenario

    t0 = time.perf_counter()
    try:
        report = run_scenario(scenario, params)
    except Exception as exc:  # noqa: BLE001 - a failing trial must never crash the campaign
        return failed_trial(scenario, cell, trial, params, describe_exception(exc), time.perf_counter() - t0)
    return {"cell": cell, "trial": trial, **_jsonable(report)}


def failed_trial(scenario: str, cell: int, trial: int, params: dict[str, Any], error: str,
                 wall_time_s: float = 0.0) -> dict[str, Any]:
    """The record of a trial that raised (or whose worker died)."""
    return {"cell": cell, "trial": trial, "scenario": scenario, "success": False, "params": _jsonable(params),
            "metrics": {}, "trace": [], "controller": None, "sim_time_s": 0.0, "wall_time_s": wall_time_s,
            "error": error}


def describe_exception(exc: BaseException) -> str:
    """``Type: message (at file.py:line)``: one line, no traceback."""
    where = ""
    tb = traceback.extract_tb(exc.__traceback__) if exc.__traceback__ else []
    if tb:
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})"
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}{where}" if msg else f"{type(exc).__name__}{where}"


def _jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays converted, non-finite floats to ``None``."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (bool, int, float, str)) or obj is None:
        return obj
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def _worker_init(scenario: str) -> None:
    """Pool worker start: ignore SIGINT (the parent handles Ctrl-C) and load the scenario modules."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from forceskills.scenarios.registry import get_scenario

    get_scenario(scenario)


# -------------------------------------------------------------------- backends
class Executor(Protocol):
    """What the campaign loop needs from a backend."""

    #: how many trials it keeps in flight
    capacity: int

    def submit(self, spec: TrialSpec) -> None: ...

    def inflight(self) -> int: ...

    def collect(self, timeout: float) -> list[dict[str, Any]]:
        """Wait up to ``timeout`` s for trials to finish; their records."""
        ...

    def abort(self) -> None:
        """Stop now: drop queued trials, terminate running ones."""
        ...

    def close(self) -> None: ...


class InlineExecutor:
    """Runs trials one at a time in this process (tests, debugging): ``fn(scenario, cell, trial, params)``."""

    capacity = 1

    def __init__(self, scenario: str, fn: Callable[[str, int, int, dict[str, Any]], dict[str, Any]] = run_trial):
        self.scenario = scenario
        self.fn = fn
        self._queue: deque[TrialSpec] = deque()

    def submit(self, spec: TrialSpec) -> None:
        self._queue.append(spec)

    def inflight(self) -> int:
        return len(self._queue)

    def collect(self, timeout: float) -> list[dict[str, Any]]:
        if not self._queue:
            return []
        s = self._queue.popleft()
        return [self.fn(self.scenario, s.cell, s.trial, s.params)]

    def abort(self) -> None:
        self._queue.clear()

    def close(self) -> None:
        self._queue.clear()


class LocalExecutor:
    """A process pool (spawn start method) of ``workers`` processes.

    The workers ignore SIGINT (inherited ``SIG_IGN`` at spawn, then again in
    the initializer), so a Ctrl-C in a terminal reaches only the parent. If a
    worker dies (a segfault in native code), the pool is rebuilt; the trials
    that were in flight are retried once and recorded as failed the second
    time.
    """

    def __init__(self, scenario: str, workers: int):
        import multiprocessing as mp

        self.scenario = scenario
        self.workers = workers
        self.capacity = 2 * workers
        self._ctx = mp.get_context("spawn")
        self._futures: dict[Future[dict[str, Any]], TrialSpec] = {}
        self._attempts: dict[tuple[int, int], int] = {}
        self._completed = 0
        self._rebuilt = False
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=_worker_init,
                                   initargs=(self.scenario,))

    def submit(self, spec: TrialSpec) -> None:
        # the processes are spawned on the first submissions: keep SIGINT ignored
        # meanwhile so that they inherit SIG_IGN and a Ctrl-C never reaches them
        spawning = len(getattr(self._pool, "_processes", {}) or {}) < self.workers
        old = signal.getsignal(signal.SIGINT) if spawning else None
        if spawning and _is_main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            fut = self._pool.submit(run_trial, self.scenario, spec.cell, spec.trial, spec.params)
        finally:
            if spawning and _is_main_thread():
                signal.signal(signal.SIGINT, old)
        self._futures[fut] = spec

    def inflight(self) -> int:
        return len(self._futures)

    def collect(self, timeout: float) -> list[dict[str, Any]]:
        if not self._futures:
            return []
        done, _ = futures_wait(list(self._futures), timeout=timeout, return_when=FIRST_COMPLETED)
        out: list[dict[str, Any]] = []
        crashed: list[TrialSpec] = []
        for fut in done:
            spec = self._futures.pop(fut)
            exc = fut.exception()
            if exc is None:
                out.append(fut.result())
                self._completed += 1
            elif isinstance(exc, BrokenProcessPool):
                crashed.append(spec)
            else:  # the result could not be sent back (unpicklable), or similar
                out.append(failed_trial(self.scenario, spec.cell, spec.trial, spec.params,
                                        describe_exception(exc)))
        if crashed and self._completed == 0 and not self._rebuilt:
            self._rebuilt = True
            # no trial ever came back: the workers die at start-up, retrying is pointless
            self.abort()
            raise CampaignError(
                "the worker processes died before finishing any trial: the first trials crash them, or they cannot "
                "start (with the spawn start method, a script "
                "that runs a campaign must guard its entry point with `if __name__ == '__main__':`)")
        if crashed:
            self._rebuilt = True
            # a worker died: the pool is unusable and every trial in flight is lost;
            # rebuild it and retry those trials once
            crashed += list(self._futures.values())
            self._futures.clear()
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
            for spec in crashed:
                key = (spec.cell, spec.trial)
                self._attempts[key] = self._attempts.get(key, 0) + 1
                if self._attempts[key] >= 2:
                    out.append(failed_trial(self.scenario, spec.cell, spec.trial, spec.params,
                                            "worker process died (killed, or crashed in native code)"))
                else:
                    self.submit(spec)
        return out

    def abort(self) -> None:
        procs = list((getattr(self._pool, "_processes", None) or {}).values())
        terminate = getattr(self._pool, "terminate_workers", None)  # Python >= 3.14
        self._pool.shutdown(wait=False, cancel_futures=True)
        if terminate is not None:
            try:
                terminate()
            except Exception:  # noqa: BLE001 - best effort
                pass
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=1.0)
        self._futures.clear()

    def close(self) -> None:
        self._pool.shutdown(wait=True)


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def import_ray() -> Any:
    """``ray``, or a :class:`ConfigError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install 'forceskills[cluster]'") from None
    return ray


class RayExecutor:
    """The same trials as Ray tasks, on the cluster at ``address`` or on a local instance.

    A local instance is started with ``num_cpus=workers`` (and stopped at the
    end); if Ray is already initialised in this process, that instance is used
    and left running.
    """

    def __init__(self, scenario: str, workers: int | None, address: str | None):
        ray = import_ray()
        self.ray = ray
        self.scenario = scenario
        self._owns = False
        if not ray.is_initialized():
            import logging

            kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING,
                                      "log_to_driver": False}
            try:
                if address:
                    ray.init(address=address, **kwargs)
                else:
                    ray.init(num_cpus=workers or os.cpu_count() or 1, **kwargs)
            except Exception as exc:  # noqa: BLE001 - connection errors of all kinds
                raise ConfigError(f"cannot start or reach Ray ({address or 'local'}): "
                                  f"{describe_exception(exc)}") from None
            self._owns = True
        cpus = int(ray.cluster_resources().get("CPU", workers or 1))
        self.workers = workers or max(1, cpus)
        self.capacity = 2 * self.workers
        self._remote = ray.remote(num_cpus=1, max_retries=1)(run_trial)
        self._refs: dict[Any, TrialSpec] = {}

    def submit(self, spec: TrialSpec) -> None:
        ref = self._remote.remote(self.scenario, spec.cell, spec.trial, spec.params)
        self._refs[ref] = spec

    def inflight(self) -> int:
        return len(self._refs)

    def collect(self, timeout: float) -> list[dict[str, Any]]:
        if not self._refs:
            return []
        ready, _ = self.ray.wait(list(self._refs), num_returns=1, timeout=timeout)
        out: list[dict[str, Any]] = []
        for ref in ready:
            spec = self._refs.pop(ref)
            try:
                out.append(self.ray.get(ref))
            except Exception as exc:  # noqa: BLE001 - worker died, task error, ...
                out.append(failed_trial(self.scenario, spec.cell, spec.trial, spec.params,
                                        f"ray: {describe_exception(exc)}"))
        return out

    def abort(self) -> None:
        for ref in list(self._refs):
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - best effort
                pass
        self._refs.clear()
        self.close()

    def close(self) -> None:
        if self._owns and self.ray.is_initialized():
            self.ray.shutdown()
            self._owns = False


# -------------------------------------------------------------------- progress
class Progress:
    """A plain-text progress bar on a stream: ``[ 37/120]  31% ok 35 fail 2  elapsed 00:12  ETA 00:42``.

    On a terminal it redraws one line; otherwise it prints a line at every
    10 % (and at the end).
    """

    def __init__(self, total: int, done: int = 0, stream: TextIO | None = None, label: str = ""):
        self.total = total
        self.start_done = done
        self.done = done
        self.ok = 0
        self.failed = 0
        self.label = label
        self.stream = stream
        self.t0 = time.monotonic()
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._last_decile = -1
        self._last_draw = 0.0

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        if record.get("success"):
            self.ok += 1
        else:
            self.failed += 1
        self.draw()

    def line(self) -> str:
        w = len(str(self.total))
        pct = 100.0 * self.done / self.total if self.total else 100.0
        elapsed = time.monotonic() - self.t0
        new = self.done - self.start_done
        remaining = self.total - self.done
        eta = _hms(elapsed / new * remaining) if new > 0 else "--:--"
        return (f"{self.label}[{self.done:>{w}}/{self.total}] {pct:3.0f}%  ok {self.ok} failed {self.failed}"
                f"  elapsed {_hms(elapsed)}  ETA {eta}")

    def draw(self, force: bool = False) -> None:
        if self.stream is None:
            return
        if self.tty:
            now = time.monotonic()
            if force or now - self._last_draw > 0.1 or self.done == self.total:
                self.stream.write("\r" + self.line() + "\033[K")
                self.stream.flush()
                self._last_draw = now
            return
        decile = int(10 * self.done / self.total) if self.total else 10
        if decile != self._last_decile or force:
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def finish(self) -> None:
        if self.stream is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


# ----------------------------------------------------------------- aggregation
def _num(v: Any) -> float | None:
    """A finite number (not a bool), or None."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _pick_metric(trials: Iterable[dict[str, Any]], names: Sequence[str]) -> str | None:
    present: set[str] = set()
    for t in trials:
        present.update(k for k, v in (t.get("metrics") or {}).items() if _num(v) is not None)
    for n in names:
        if n in present:
            return n
    return None


def _time_metric(trials: Sequence[dict[str, Any]]) -> str:
    name = _pick_metric(trials, TIME_METRICS)
    if name is None:  # any other "..._time_s" metric
        present = sorted({k for t in trials for k, v in (t.get("metrics") or {}).items()
                          if k.endswith("_time_s") and k != "wall_time_s" and _num(v) is not None})
        name = present[0] if present else None
    return name or "sim_time_s"


def trial_time(t: dict[str, Any], metric: str) -> float | None:
    """The trial's time to complete: the metric, else its simulated time."""
    if metric != "sim_time_s":
        v = _num((t.get("metrics") or {}).get(metric))
        if v is not None:
            return v
    return _num(t.get("sim_time_s"))


def force_bound_margin(t: dict[str, Any]) -> float | None:
    """How far inside ``[f_min, f_max]`` the true force stayed (negative: outside), if known."""
    m, p = t.get("metrics") or {}, t.get("params") or {}
    fmin, fmax = _num(m.get("force_min_N")), _num(m.get("force_max_N"))
    for lo_k, hi_k in BOUND_PARAMS:
        lo, hi = _num(p.get(lo_k)), _num(p.get(hi_k))
        if lo is not None and hi is not None and (fmin is not None or fmax is not None):
            margins = []
            if fmin is not None:
                margins.append(fmin - lo)
            if fmax is not None:
                margins.append(hi - fmax)
            return min(margins)
    return None


def force_bound_violation(t: dict[str, Any]) -> float | None:
    """How far the true force left ``[f_min, f_max]`` (0 inside), or the scenario's own figure."""
    margin = force_bound_margin(t)
    if margin is not None:
        return max(0.0, -margin)
    m = t.get("metrics") or {}
    for k in VIOLATION_METRICS:
        v = _num(m.get(k))
        if v is not None:
            return v
    return None


def _stats(values: Sequence[float], *which: str) -> dict[str, float | None]:
    if not values:
        return {w: None for w in which}
    funcs: dict[str, Callable[[Sequence[float]], float]] = {
        "mean": lambda v: float(np.mean(v)), "min": lambda v: float(min(v)), "max": lambda v: float(max(v))}
    return {w: funcs[w](values) for w in which}


def aggregate(spec: CampaignSpec, trials: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per cell (finished trials only).

    ``n`` trials, ``errors``, ``success_rate``; ``time_s`` (mean/max over the
    successful trials, from the metric named in ``time_s.metric``);
    ``peak_force_N`` (mean/max); ``force_bound_violation_N`` (mean/max, 0
    inside the bound) and ``force_bound_margin_N`` (min); ``metrics``: every
    numeric metric's mean/min/max and every boolean metric's rate.
    """
    tmetric = _time_metric(trials)
    fmetric = _pick_metric(trials, PEAK_FORCE_METRICS)
    by_cell: dict[int, list[dict[str, Any]]] = {}
    for t in trials:
        by_cell.setdefault(int(t["cell"]), []).append(t)
    out: list[dict[str, Any]] = []
    for c, cell in enumerate(spec.cells()):
        ts = by_cell.get(c, [])
        ok = [t for t in ts if "error" not in t]
        entry: dict[str, Any] = {
            "cell": c, "params": cell, "n": len(ts), "errors": len(ts) - len(ok),
            "success_rate": (sum(bool(t.get("success")) for t in ts) / len(ts)) if ts else None,
        }
        times = [v for t in ok if t.get("success") and (v := trial_time(t, tmetric)) is not None]
        entry["time_s"] = {"metric": tmetric, **_stats(times, "mean", "max")}
        forces = [v for t in ok if fmetric and (v := _num(t["metrics"].get(fmetric))) is not None]
        entry["peak_force_N"] = {"metric": fmetric, **_stats(forces, "mean", "max")}
        viol = [v for t in ok if (v := force_bound_violation(t)) is not None]
        entry["force_bound_violation_N"] = _stats(viol, "mean", "max")
        margins = [v for t in ok if (v := force_bound_margin(t)) is not None]
        entry["force_bound_margin_N"] = _stats(margins, "min")
        metrics: dict[str, dict[str, float | None]] = {}
        names: list[str] = []
        for t in ok:
            names.extend(k for k in t["metrics"] if k not in names)
        for k in names:
            vals = [t["metrics"][k] for t in ok if k in t["metrics"]]
            bools = [v for v in vals if isinstance(v, (bool, np.bool_))]
            nums = [f for v in vals if (f := _num(v)) is not None]
            if bools and len(bools) == len(vals):
                metrics[k] = {"rate": sum(map(bool, bools)) / len(bools)}
            elif nums:
                metrics[k] = _stats(nums, "mean", "min", "max")
        entry["metrics"] = metrics
        out.append(entry)
    return out


def _now() -> str:
    return datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")


def build_report(spec: CampaignSpec, trials: Sequence[dict[str, Any]], meta: dict[str, Any],
                 interrupted: bool) -> dict[str, Any]:
    """The campaign report: ``{"scenario", "campaign", "aggregate", "trials", "interrupted"}``.

    ``campaign`` holds the definition (grid, random, trials, seed, set) and
    the run's ``meta`` (backend, workers, started, finished, ...).
    """
    ordered = sorted(trials, key=lambda t: (int(t["cell"]), int(t["trial"])))
    n_total = len(spec.cells()) * spec.trials
    return {
        "format": FORMAT,
        "scenario": spec.scenario,
        "campaign": {**spec.definition(), "cells": len(spec.cells()), "total_trials": n_total, **meta},
        "aggregate": aggregate(spec, ordered),
        "trials": ordered,
        "interrupted": bool(interrupted),
        "complete": len(ordered) >= n_total,
    }


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to a temp file beside ``path`` and rename it over ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=str(path.parent))
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load_report(path: str | Path) -> dict[str, Any]:
    """Read a campaign report (ConfigError if missing or not JSON)."""
    p = Path(path)
    try:
        report = json.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"--resume: no such file {p}") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--resume: cannot read {p}: {exc}") from None
    if not isinstance(report, dict) or "campaign" not in report or "trials" not in report:
        raise ConfigError(f"--resume: {p} is not a campaign report")
    return report


def check_resume(spec: CampaignSpec, report: dict[str, Any]) -> list[dict[str, Any]]:
    """The old report's finished trials, after checking it is the same campaign.

    Same scenario, same definition (grid keys in the same order with the same
    values, random ranges, trials, seed, fixed keys), and every old trial's
    parameters equal to the ones the definition gives it.
    """
    if report.get("scenario") != spec.scenario:
        raise ConfigError(f"--resume: the report is for scenario '{report.get('scenario')}', "
                          f"not '{spec.scenario}'")
    old = spec_from_report(report)
    mine = json.loads(json.dumps(spec.definition()))
    theirs = json.loads(json.dumps(old.definition()))
    if list(mine["grid"].items()) != list(theirs["grid"].items()) or any(
            mine[k] != theirs[k] for k in ("random", "trials", "seed", "set")):
        diff = [k for k in ("grid", "random", "trials", "seed", "set")
                if (list(mine[k].items()) if isinstance(mine[k], dict) else mine[k])
                != (list(theirs[k].items()) if isinstance(theirs[k], dict) else theirs[k])]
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
        want = json.loads(json.dumps(_jsonable(expected[key])))
        bad = [k for k, v in want.items() if params.get(k) != v]
        if bad:
            raise ConfigError(f"--resume: trial (cell {key[0]}, trial {key[1]}) ran with other values of "
                              f"{', '.join(bad)}")
        kept.setdefault(key, t)
    return list(kept.values())


# --------------------------------------------------------------------- running
@dataclass
class CampaignResult:
    """What :func:`run_campaign` returns."""

    report: dict[str, Any]
    interrupted: bool
    ran: int
    wall_s: float


def make_executor(spec: CampaignSpec, backend: str, workers: int | None, address: str | None) -> Executor:
    """The executor for ``backend`` (``local``, ``ray`` or ``inline``)."""
    if backend == "local":
        return LocalExecutor(spec.scenario, workers or os.cpu_count() or 1)
    if backend == "ray":
        return RayExecutor(spec.scenario, workers, address)
    if backend == "inline":
        return InlineExecutor(spec.scenario)
    raise ConfigError(f"unknown backend '{backend}' (local, ray)")


def run_campaign(spec: CampaignSpec, *, backend: str = "local", workers: int | None = None,
                 address: str | None = None, report_path: str | Path | None = None,
                 resume: dict[str, Any] | None = None, progress: TextIO | None = None,
                 save_every: int = 5, save_interval_s: float = 10.0,
                 executor: Executor | None = None) -> CampaignResult:
    """Run (or continue) a campaign; returns its report.

    ``resume`` is an earlier report of the same campaign: its trials are kept
    as they are and skipped. The report is written to ``report_path`` (if
    given) atomically after every ``save_every`` completed trials or
    ``save_interval_s`` seconds, and at the end. A KeyboardInterrupt stops
    scheduling, aborts the executor and returns with ``interrupted=True``.
    ``executor`` overrides ``backend`` (tests).
    """
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if backend not in ("local", "ray", "inline") and executor is None:
        raise ConfigError(f"unknown backend '{backend}' (local, ray)")
    if address and backend != "ray":
        raise ConfigError("--address is only for --backend ray")
    path = Path(report_path) if report_path else None
    if path is not None and not path.resolve().parent.is_dir():
        raise ConfigError(f"--report: directory {path.resolve().parent} does not exist")
    all_trials = spec.expand()
    done: list[dict[str, Any]] = check_resume(spec, resume) if resume is not None else []
    done_keys = {(int(t["cell"]), int(t["trial"])) for t in done}
    todo = deque(s for s in all_trials if (s.cell, s.trial) not in done_keys)
    old_meta = (resume or {}).get("campaign", {})
    started = old_meta.get("started") or _now()
    n_workers = workers or (os.cpu_count() or 1)
    if backend == "local":
        n_workers = max(1, min(n_workers, len(todo) or 1))
    meta: dict[str, Any] = {"backend": backend, "workers": n_workers, "address": address, "started": started,
                            "finished": None}
    if resume is not None:
        meta["resumed"] = [*old_meta.get("resumed", []), _now()]
    bar = Progress(len(all_trials), len(done), progress, label=f"{spec.scenario} ")

    def save(interrupted: bool) -> dict[str, Any]:
        rep = build_report(spec, done, meta, interrupted)
        if path is not None:
            write_json_atomic(path, rep)
        return rep

    t0 = time.monotonic()
    ran = 0
    interrupted = False
    ex: Executor | None = executor
    if todo:
        try:
            if ex is None:
                ex = make_executor(spec, backend, workers if backend == "ray" else n_workers, address)
                if backend == "ray":
                    meta["workers"] = getattr(ex, "workers", n_workers)
            bar.t0 = time.monotonic()  # the ETA counts from the first submission, not the startup
            bar.draw(force=True)
            unsaved, last_save = 0, time.monotonic()
            while todo or ex.inflight():
                while todo and ex.inflight() < ex.capacity:
                    ex.submit(todo.popleft())
                for rec in ex.collect(0.5):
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
            if ex is not None:
                ex.abort()
        else:
            ex.close()
        finally:
            bar.finish()
    meta["finished"] = _now()
    report = save(interrupted)
    return CampaignResult(report, interrupted, ran, time.monotonic() - t0)


# ------------------------------------------------------------------ formatting
def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        if v == 0:
            return "0"
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def format_table(report: dict[str, Any]) -> str:
    """The aggregate as a Markdown pipe table (one row per cell)."""
    agg = report["aggregate"]
    keys = list(report["campaign"]["grid"])
    head = [*keys, "n", "success", "time mean [s]", "time max [s]", "peak F mean [N]", "peak F max [N]",
            "bound margin min [N]", "violation max [N]"]
    if any(a["errors"] for a in agg):
        head.append("errors")
    rows = []
    for a in agg:
        row = [_fmt(a["params"][k], 6) for k in keys]
        sr = a["success_rate"]
        row += [str(a["n"]), "-" if sr is None else f"{100 * sr:.0f}%",
                _fmt(a["time_s"]["mean"]), _fmt(a["time_s"]["max"]),
                _fmt(a["peak_force_N"]["mean"]), _fmt(a["peak_force_N"]["max"]),
                _fmt(a["force_bound_margin_N"]["min"]), _fmt(a["force_bound_violation_N"]["max"])]
        if len(head) > len(row):
            row.append(str(a["errors"]))
        rows.append(row)
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(head, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.rjust(w) for c, w in zip(r, widths)) + " |" for r in rows]
    tm = agg[0]["time_s"]["metric"] if agg else "sim_time_s"
    fm = agg[0]["peak_force_N"]["metric"] if agg else None
    lines.append(f"(time: {tm} of the successful trials; peak force: {fm or 'n/a'})")
    return "\n".join(lines)


def resume_command(spec: CampaignSpec, report_path: str | Path, backend: str, workers: int | None,
                   address: str | None) -> str:
    """The command line that continues this campaign from its report."""
    parts = ["forceskills", "campaign", spec.scenario]
    for k, vals in spec.grid.items():
        parts += ["--grid", f"{k}={','.join(_arg(v) for v in vals)}"]
    for k, (lo, hi) in spec.random.items():
        parts += ["--random", f"{k}={_arg(lo)}:{_arg(hi)}"]
    for k, v in spec.fixed.items():
        parts += ["--set", f"{k}={_arg(v)}"]
    parts += ["--trials", str(spec.trials), "--seed", str(spec.seed)]
    if backend != "local":
        parts += ["--backend", backend]
    if address:
        parts += ["--address", address]
    if workers:
        parts += ["--workers", str(workers)]
    parts += ["--report", str(report_path), "--resume", str(report_path)]
    return " ".join(shlex.quote(p) for p in parts)


def _arg(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


# ------------------------------------------------------------------------- CLI
def _cmd_campaign(args: argparse.Namespace) -> int:
    spec = parse_campaign(args.scenario, args.grid or [], args.random or [], args.trials, args.seed,
                          args.set or [])
    if args.backend == "ray":
        import_ray()  # a clear error before anything runs
    if args.plot:
        from forceskills.analysis.campaign_plot import check_plot_args

        check_plot_args(spec, args.plot, args.plot_axes)
    if args.address and args.backend != "ray":
        raise ConfigError("--address is only for --backend ray")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    if args.save_every < 1:
        raise ConfigError(f"--save-every must be at least 1, got {args.save_every}")
    resume = load_report(args.resume) if args.resume else None
    if resume is not None:
        check_resume(spec, resume)  # fail before anything runs
    report_path = Path(args.report or args.resume or f"campaign-{spec.scenario}.json")
    n = len(spec.cells()) * spec.trials
    if spec.trials > 1 and not spec.random and "seed" not in {p.key for p in _params(spec.scenario)}:
        print(f"note: scenario '{spec.scenario}' has no seed key: the {spec.trials} trials of a cell are repeats",
              file=sys.stderr)
    print(f"campaign {spec.scenario}: {len(spec.cells())} cells x {spec.trials} trials = {n} trials, "
          f"backend {args.backend}" + (f", resuming from {args.resume}" if resume is not None else ""),
          file=sys.stderr)
    result = run_campaign(spec, backend=args.backend, workers=args.workers, address=args.address,
                          report_path=report_path, resume=resume, progress=sys.stderr,
                          save_every=args.save_every)
    rep = result.report
    print(format_table(rep))
    errors = [t for t in rep["trials"] if "error" in t]
    if errors:
        print(f"{len(errors)} trial(s) raised; first: cell {errors[0]['cell']} trial {errors[0]['trial']}: "
              f"{errors[0]['error']}")
    print(f"report written to {report_path} ({len(rep['trials'])}/{n} trials, {result.ran} run now "
          f"in {result.wall_s:.1f} s)")
    if args.plot and rep["trials"]:
        from forceskills.analysis.campaign_plot import plot_success_map

        info = plot_success_map(rep, args.plot, axes=args.plot_axes)
        print(f"plot written to {args.plot} ({len(info['panels'])} panel(s): {info['y']} against {info['x']})")
    if result.interrupted:
        print(f"interrupted: {len(rep['trials'])}/{n} trials kept in {report_path}; resume with:\n  "
              + resume_command(spec, report_path, args.backend, args.workers, args.address), file=sys.stderr)
        return 130
    return 0


def _params(scenario: str) -> Sequence[Any]:
    from forceskills.scenarios.registry import get_scenario

    return get_scenario(scenario).params


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``forceskills campaign`` to the CLI."""
    c = sub.add_parser(
        "campaign",
        help="run a scenario over a parameter grid / random samples in parallel and aggregate success maps",
        description="Run SCENARIO over the cartesian product of the --grid values (cells), --trials times per "
                    "cell, with --random keys sampled per trial; aggregate per cell. See docs/campaigns.md.")
    c.add_argument("scenario", help="scenario name (see `forceskills scenarios`)")
    c.add_argument("--grid", action="append", metavar="KEY=v1,v2,...", help="a grid key and its values")
    c.add_argument("--random", action="append", metavar="KEY=lo:hi", help="a key drawn uniformly per trial")
    c.add_argument("--trials", type=int, default=1, metavar="N", help="trials per cell (default 1)")
    c.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed (default 0)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", help="fix a scenario parameter")
    c.add_argument("--workers", type=int, metavar="N", help="parallel workers (default: the number of cores)")
    c.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool (default) or Ray tasks (needs forceskills[cluster])")
    c.add_argument("--address", metavar="ADDR", help="Ray cluster address (default: start a local instance)")
    c.add_argument("--report", metavar="FILE.json",
                   help="the report (default: the --resume file, else campaign-SCENARIO.json)")
    c.add_argument("--plot", metavar="FILE.png", help="draw the success map (needs matplotlib)")
    c.add_argument("--plot-axes", metavar="X,Y[,PANEL]",
                   help="grid keys of the map (default: x_offset_mm,phi_offset_deg if present, else the first "
                        "two grid keys; panels: program, else the third grid key)")
    c.add_argument("--resume", metavar="FILE.json", help="continue the campaign of this report")
    c.add_argument("--save-every", type=int, default=5, metavar="N",
                   help="write the report every N finished trials (default 5; also every 10 s)")
    c.set_defaults(func=_cmd_campaign)


# ------------------------------------------------------------------- benchmark
#: the fixed campaign of the throughput benchmark
BENCH_SCENARIO = "force-bound"
BENCH_GRID = {"stiffness_N_m": [1300.0, 1450.0, 1600.0, 1800.0]}
BENCH_TRIALS_PER_CELL = 6
BENCH_FIXED = {"duration_s": 2.0, "force_noise_N": 0.02}


def bench_campaign(args: argparse.Namespace | None = None) -> dict[str, Any]:
    """Campaign throughput in trials per minute for 1 and 2 local workers.

    A fixed campaign: force-bound, ``duration_s`` = 2 s (500 control cycles),
    noise 0.02 N, four stiffnesses x six seeds = 24 trials. The time is end to end (spawning
    the pool, loading the models in each worker, running, collecting), what
    a user of ``forceskills campaign`` waits for.
    """
    spec = CampaignSpec(BENCH_SCENARIO, dict(BENCH_GRID), {}, BENCH_TRIALS_PER_CELL, 0, dict(BENCH_FIXED))
    n = len(spec.expand())
    out: dict[str, Any] = {"scenario": BENCH_SCENARIO, "trials": n,
                           "set": {k: v for k, v in BENCH_FIXED.items()}}
    print(f"benchmarking campaign throughput ({n} trials of {BENCH_SCENARIO})...", flush=True)
    for w in (1, 2):
        t0 = time.perf_counter()
        res = run_campaign(spec, backend="local", workers=w)
        wall = time.perf_counter() - t0
        ok = sum(1 for t in res.report["trials"] if "error" not in t)
        out[f"workers_{w}"] = round(60.0 * ok / wall, 1)
        out[f"wall_s_workers_{w}"] = round(wall, 2)
        print(f"  campaign workers={w} done", flush=True)
    return {"campaign_throughput": out}
