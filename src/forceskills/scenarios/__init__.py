"""Scenarios runnable as ``forceskills run NAME`` (registry in :mod:`.registry`)."""

from forceskills.scenarios.registry import SCENARIOS, Param, Scenario, get_scenario, parse_sets, run_scenario

__all__ = ["SCENARIOS", "Param", "Scenario", "get_scenario", "parse_sets", "run_scenario"]
