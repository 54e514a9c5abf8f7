"""Scenario registry, typed parameters with units, and the report format.

A report is JSON:
``{"scenario", "success", "params", "metrics": {...}, "trace": [...],
"controller": {"cycles", "cycle_us": {"median", "p99", "p999", "max"},
"qp_failures", "failure_reasons", "infeasible_groups", "scaled_cycles"[, "kernels_compiled_in_loop"]},
"sim_time_s", "wall_time_s"}``, written strictly
(:func:`report_json`: a non-finite number is ``null``, as in the campaigns).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from forceskills.errors import ConfigError


@dataclass(frozen=True)
class Param:
    """One ``--set`` key: name (with its unit in the name where it has one), unit, default."""

    key: str
    default: Any
    unit: str = ""
    help: str = ""
    kind: type = float
    lo: float = -math.inf
    hi: float = math.inf
    choices: tuple[str, ...] = ()

    def parse(self, text: str) -> Any:
        if self.kind is bool:
            t = text.strip().lower()
            if t in ("1", "true", "yes", "on"):
                return True
            if t in ("0", "false", "no", "off"):
                return False
            raise ConfigError(f"{self.key}: expected true/false, got '{text}'")
        if self.kind is str:
            if self.choices and text not in self.choices:
                raise ConfigError(f"{self.key}: expected one of {', '.join(self.choices)}, got '{text}'")
            return text
        try:
            val = self.kind(text)
        except ValueError:
            raise ConfigError(f"{self.key}: expected a number{f' in {self.unit}' if self.unit else ''}, "
                              f"got '{text}'") from None
        self.check(val)
        return val

    def check(self, val: Any) -> None:
        if self.kind in (int, float):
            if not math.isfinite(float(val)):
                raise ConfigError(f"{self.key}: must be finite, got {val}")
            if not (self.lo <= float(val) <= self.hi):
                raise ConfigError(f"{self.key}: {val} is out of range [{self.lo}, {self.hi}] {self.unit}".rstrip())

    def describe(self) -> str:
        rng = ""
        if self.kind in (int, float) and (math.isfinite(self.lo) or math.isfinite(self.hi)):
            def fmt(x: float) -> str:  # an int key's bounds in full: 2147483648, not 2.14748e+09
                return f"{int(x)}" if self.kind is int and math.isfinite(x) else f"{x:g}"
            rng = f" [{fmt(self.lo)}..{fmt(self.hi)}]"
        unit = f" {self.unit}" if self.unit else ""
        ch = f" ({'|'.join(self.choices)})" if self.choices else ""
        return f"{self.key}={self.default}{unit}{rng}{ch}  {self.help}".rstrip()


@dataclass
class RunOptions:
    """What the user asked of a run beyond its parameters.

    ``progress(sim_t, total_t, state)`` is called a few times per simulated
    second; ``video``/``viewer``/``snapshots`` ((simulated time s, PNG path)
    pairs: one frame of the overview camera each) are honoured by scenarios
    with a renderer (the MuJoCo ones) and refused with a clear error by the
    others."""

    progress: Callable[[float, float, str], None] | None = None
    video: str | None = None
    viewer: bool = False
    snapshots: tuple[tuple[float, str], ...] = ()


RunFn = Callable[[dict[str, Any], RunOptions], "ScenarioOutcome"]


@dataclass
class ScenarioOutcome:
    """What a scenario's run function returns; the registry adds timing."""

    success: bool
    metrics: dict[str, Any]
    trace: list[dict[str, Any]] = field(default_factory=list)
    cycle_times_s: Sequence[float] | np.ndarray = ()
    qp_failures: int = 0
    sim_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)
    #: time series for --log and --plot (each a 1-D array over cycles; "t" is time)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    #: horizontal reference lines for the plot: (series name, value, label)
    lines: list[tuple[str, float, str]] = field(default_factory=list)
    #: flagged controller cycles by reason, stage-1 infeasibilities by constraint group
    failure_reasons: dict[str, int] = field(default_factory=dict)
    infeasible_groups: dict[str, int] = field(default_factory=dict)
    #: cycles whose motion level was slowed along its direction (priorities, docs/controller.md)
    scaled_cycles: int = 0
    #: kernels compiled inside the program's loop (an executor's run; None: a loop that does not count)
    kernels_compiled_in_loop: int | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    params: tuple[Param, ...]
    run: RunFn
    #: whether the scenario renders (--video, --viewer)
    renders: bool = False
    #: what a run checks of its full parameters before anything is built (its program file and
    #: text), raising ConfigError; run_scenario calls it, a campaign for every cell before the first trial
    check: Callable[[dict[str, Any]], None] | None = None
    #: whether a run records time series (for --plot; --log then holds only the trace)
    series: bool = True

    def param(self, key: str) -> Param:
        for p in self.params:
            if p.key == key:
                return p
        raise ConfigError(self.unknown_key_message(key))

    def unknown_key_message(self, key: str) -> str:
        valid = "\n".join(f"  {p.describe()}" for p in self.params)
        return f"scenario '{self.name}' has no key '{key}'; valid keys:\n{valid}"

    def defaults(self) -> dict[str, Any]:
        return {p.key: p.default for p in self.params}


SCENARIOS: dict[str, Scenario] = {}


def register(s: Scenario) -> Scenario:
    SCENARIOS[s.name] = s
    return s


def _load_all() -> None:
    # importing the modules registers their scenarios
    from forceskills.scenarios import assembly_scenarios, controller_scenarios, fault_injection  # noqa: F401


def get_scenario(name: str) -> Scenario:
    _load_all()
    if name not in SCENARIOS:
        raise ConfigError(f"no scenario '{name}'; scenarios: {', '.join(sorted(SCENARIOS))}")
    return SCENARIOS[name]


def parse_sets(scenario: Scenario, sets: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings to a full parameter dict (defaults filled in)."""
    params = scenario.defaults()
    given: set[str] = set()
    for item in sets:
        if "=" not in item:
            raise ConfigError(f"--set expects KEY=VALUE, got '{item}'")
        key, _, value = item.partition("=")
        key = key.strip()
        params[key] = scenario.param(key).parse(value.strip())
        if key in given:  # the last one would win, silently (a campaign refuses it too)
            raise ConfigError(f"--set {key} given twice")
        given.add(key)
    return params


def cycle_stats(times_s: Sequence[float] | np.ndarray) -> dict[str, float]:
    if len(times_s) == 0:
        return {"median": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0}
    us = np.asarray(times_s) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
            "p999": float(np.percentile(us, 99.9)), "max": float(us.max())}


def strict(value: Any) -> Any:
    """``value`` as plain JSON data: non-finite floats become None, numpy scalars and
    arrays plain numbers and lists, tuples lists, keys strings; anything else its str."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, np.bool_):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict(value.tolist())
    return str(value)


def report_json(report: dict[str, Any]) -> str:
    """The report as strict JSON text (RFC 8259: no NaN or Infinity; they are ``null``)."""
    return json.dumps(strict(report), indent=2, allow_nan=False)


def check_one_cycle(params: dict[str, Any]) -> None:
    """A run's ``duration_s`` holds at least one control period ``ts`` (its own, else 4 ms): both may be
    within their ranges and still give no cycle (``duration_s=0.01``, ``ts=0.02``: round(0.5) is 0)."""
    d, ts = params.get("duration_s"), params.get("ts", 0.004)
    if isinstance(d, (int, float)) and isinstance(ts, (int, float)) and ts > 0 and round(d / ts) < 1:
        raise ConfigError(f"duration_s {d:g} s is shorter than one control period ({ts:g} s): no cycle would run")


def check_before_run(sc: Scenario, params: dict[str, Any]) -> None:
    """What a run checks of its full parameters before anything is built: one control cycle at least, and
    the scenario's own ``check`` (its program)."""
    check_one_cycle(params)
    if sc.check is not None:
        sc.check(params)


def run_scenario(name: str, params: dict[str, Any] | None = None, options: RunOptions | None = None,
                 outcome_sink: list[ScenarioOutcome] | None = None) -> dict[str, Any]:
    """Run a scenario with a (partial) parameter dict; returns the report.
    ``outcome_sink`` receives the raw outcome (time series for --log/--plot)."""
    sc = get_scenario(name)
    options = options or RunOptions()
    if (options.video or options.viewer or options.snapshots) and not sc.renders:
        raise ConfigError(f"scenario '{name}' has no renderer: --video, --viewer and snapshots need a MuJoCo "
                          "scenario")
    full = sc.defaults()
    for k, v in (params or {}).items():
        p = sc.param(k)
        if p.kind in (int, float):
            try:
                v = p.kind(v)
            except (TypeError, ValueError):
                raise ConfigError(f"{k}: expected a number, got {v!r}") from None
        p.check(v)
        full[k] = v
    check_before_run(sc, full)
    t0 = time.perf_counter()
    out = sc.run(full, options)
    wall = time.perf_counter() - t0
    report: dict[str, Any] = {
        "scenario": name,
        # a run in which no control cycle ran has shown nothing: not a pass
        "success": bool(out.success) and (len(out.cycle_times_s) > 0 or out.sim_time_s > 0),
        "params": full,
        "metrics": out.metrics,
        "trace": out.trace,
        "controller": {"cycles": len(out.cycle_times_s), "cycle_us": cycle_stats(out.cycle_times_s),
                       "qp_failures": int(out.qp_failures), "failure_reasons": dict(out.failure_reasons),
                       "infeasible_groups": dict(out.infeasible_groups),
                       "scaled_cycles": int(out.scaled_cycles)},
        "sim_time_s": float(out.sim_time_s),
        "wall_time_s": wall,
    }
    if out.kernels_compiled_in_loop is not None:
        report["controller"]["kernels_compiled_in_loop"] = int(out.kernels_compiled_in_loop)
    report.update({k: v for k, v in out.extra.items() if not k.startswith("_")})
    if outcome_sink is not None:
        outcome_sink.append(out)
    return report
