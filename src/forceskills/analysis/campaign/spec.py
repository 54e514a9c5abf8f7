"""What a campaign runs: the grid, the random keys, the trials and how their seeds are derived.

A campaign's trials are a pure function of its definition (scenario, grid,
random ranges, trials, ``--seed``, seeding mode, fixed keys): the same
definition expands to the same trials with the same parameters, whichever
trials already ran. That is what makes ``--resume`` give the seeds a single
run would have given.
"""

from __future__ import annotations

import enum
import hashlib
import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forceskills.errors import ConfigError, ForceSkillsError


class Seeding(str, enum.Enum):
    """How a trial's ``seed`` parameter and random draws are derived from ``--seed``.

    ``common``: from ``(--seed, trial index)``: trial ``t`` of every cell gets
    the same noise and the same draws (common random numbers: the difference
    between two cells is the difference of their parameters, not of their
    draws). ``per-cell``: from ``(--seed, trial index, the cell's
    parameters)``: independent draws per cell, stable when the grid grows.
    """

    COMMON = "common"
    PER_CELL = "per-cell"


#: the stream tags of :class:`numpy.random.SeedSequence` entropy (seed and random draws apart)
_SEED_STREAM, _DRAW_STREAM = 0, 1


@dataclass(frozen=True)
class TrialSpec:
    """One trial: its cell, its index in the cell, and the parameters it sets."""

    cell: int
    trial: int
    params: dict[str, Any]


def cell_words(cell: dict[str, Any]) -> list[int]:
    """Four 32-bit words identifying a cell by its parameter values (canonical JSON, SHA-256).

    Independent of the cell's index, of the order of the grid keys and of
    the Python process (no ``hash()``), so a cell keeps its draws when the
    grid gains values.
    """
    text = json.dumps(cell, sort_keys=True, separators=(",", ":"), default=str)
    digest = hashlib.sha256(text.encode()).digest()
    return [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]


def _entropy(campaign_seed: int, trial: int, stream: int, cell: dict[str, Any] | None) -> list[int]:
    base = [campaign_seed, trial, stream]
    return base if cell is None else [*base, *cell_words(cell)]


def trial_seed(campaign_seed: int, trial: int, lo: int = 0, hi: int = 2**31 - 1,
               cell: dict[str, Any] | None = None) -> int:
    """The ``seed`` parameter of trial ``trial``: an integer in ``[lo, hi]``.

    ``SeedSequence([campaign_seed, trial, 0])`` (plus the cell's words in
    the per-cell mode, ``cell`` given), its first state word reduced into
    the range.
    """
    state = int(np.random.SeedSequence(_entropy(campaign_seed, trial, _SEED_STREAM, cell)).generate_state(1)[0])
    return lo + state % (hi - lo + 1)


def trial_rng(campaign_seed: int, trial: int, cell: dict[str, Any] | None = None) -> np.random.Generator:
    """The generator of trial ``trial``'s random keys (``SeedSequence([campaign_seed, trial, 1, ...])``)."""
    return np.random.default_rng(np.random.SeedSequence(_entropy(campaign_seed, trial, _DRAW_STREAM, cell)))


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
    seeding: Seeding = Seeding.COMMON

    def definition(self) -> dict[str, Any]:
        """The JSON form stored in the report's ``campaign`` block (and compared on resume)."""
        return {
            "grid": {k: list(v) for k, v in self.grid.items()},
            "random": {k: [lo, hi] for k, (lo, hi) in self.random.items()},
            "trials": self.trials,
            "seed": self.seed,
            "seeding": Seeding(self.seeding).value,
            "set": dict(self.fixed),
        }

    def cells(self) -> list[dict[str, Any]]:
        """Every grid combination, row-major in the order of the grid keys (one empty cell without a grid)."""
        keys = list(self.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.grid[k] for k in keys))]

    def expand(self) -> list[TrialSpec]:
        """All trials: cells x trials, with the derived seeds and random samples."""
        from forceskills.scenarios.registry import get_scenario

        params = {p.key: p for p in get_scenario(self.scenario).params}
        derive_seed = "seed" in params and all("seed" not in d for d in (self.grid, self.fixed, self.random))
        per_cell = Seeding(self.seeding) is Seeding.PER_CELL

        def derived(trial: int, cell: dict[str, Any] | None) -> dict[str, Any]:
            extra: dict[str, Any] = {}
            if self.random:
                rng = trial_rng(self.seed, trial, cell)
                for k, (lo, hi) in self.random.items():
                    if params[k].kind is int:
                        extra[k] = int(rng.integers(int(lo), int(hi), endpoint=True))
                    else:
                        extra[k] = float(rng.uniform(lo, hi))
            if derive_seed:
                p = params["seed"]
                extra["seed"] = trial_seed(self.seed, trial, int(max(p.lo, 0)), int(min(p.hi, 2**31 - 1)), cell)
            return extra

        common = [] if per_cell else [derived(t, None) for t in range(self.trials)]
        out: list[TrialSpec] = []
        for c, cell in enumerate(self.cells()):
            for t in range(self.trials):
                extra = derived(t, cell) if per_cell else common[t]
                out.append(TrialSpec(c, t, {**self.fixed, **cell, **extra}))
        return out


def check_cells(spec: CampaignSpec, trials: Sequence[TrialSpec]) -> None:
    """What a run checks before it starts (at least one control cycle; the
    scenario's ``check``: its program file and text) on the first trial of every
    cell, before any trial runs: a bad program is a one-line ConfigError naming
    the cell, not a campaign of failed trials."""
    from forceskills.scenarios.registry import check_before_run, get_scenario

    sc = get_scenario(spec.scenario)
    checked: set[int] = set()
    for t in trials:
        if t.cell in checked:
            continue
        checked.add(t.cell)
        try:
            check_before_run(sc, {**sc.defaults(), **t.params})
        except ForceSkillsError as exc:
            cell = spec.cells()[t.cell] if spec.grid else {}
            where = f"cell {t.cell} ({', '.join(f'{k}={v}' for k, v in cell.items())})" if cell else "every trial"
            raise ConfigError(f"{where}: {exc}") from None


def _split_key(item: str, option: str) -> tuple[str, str]:
    if "=" not in item:
        raise ConfigError(f"{option} expects KEY=..., got '{item}'")
    key, _, value = item.partition("=")
    return key.strip(), value.strip()


def parse_seeding(text: str) -> Seeding:
    """``common`` or ``per-cell``; a :class:`ConfigError` otherwise."""
    try:
        return Seeding(text)
    except ValueError:
        raise ConfigError(f"--seeds expects one of {', '.join(s.value for s in Seeding)}, got '{text}'") from None


def parse_campaign(scenario: str, grid: Sequence[str] = (), random: Sequence[str] = (), trials: int = 1,
                   seed: int = 0, sets: Sequence[str] = (), seeding: str | Seeding = Seeding.COMMON
                   ) -> CampaignSpec:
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
    mode = parse_seeding(seeding.value if isinstance(seeding, Seeding) else seeding)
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
        texts = [v.strip() for v in text.split(",")]
        if not any(texts):
            raise ConfigError(f"--grid {key}: no values")
        if not all(texts):
            raise ConfigError(f"--grid {key}: an empty value in '{text}'")
        values = [p.parse(v) for v in texts]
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
    return CampaignSpec(scenario, g, r, trials, seed, fixed, mode)


def spec_from_report(report: dict[str, Any]) -> CampaignSpec:
    """The campaign definition stored in a report (``seeding`` defaults to ``common``, as format 1 had it)."""
    try:
        c = report["campaign"]
        return CampaignSpec(
            scenario=str(report["scenario"]),
            grid={k: list(v) for k, v in c["grid"].items()},
            random={k: (v[0], v[1]) for k, v in c["random"].items()},
            trials=int(c["trials"]), seed=int(c["seed"]), fixed=dict(c["set"]),
            seeding=parse_seeding(str(c.get("seeding", Seeding.COMMON.value))),
        )
    except (KeyError, TypeError, IndexError, AttributeError) as exc:
        raise ConfigError(f"not a campaign report (missing or bad {exc})") from None
