"""Exceptions raised at the edges (loading, parsing, configuration).

The control loop itself never raises on expected conditions: it flags the
cycle instead (see ``forceskills.control.controller``).
"""

from __future__ import annotations


class ForceSkillsError(Exception):
    """Base class: an error a user can act on; the CLI prints it without a traceback."""


class RobotModelError(ForceSkillsError):
    """A robot description that cannot be loaded, or an unknown frame or joint."""


class TaskError(ForceSkillsError):
    """A task variable that cannot be built (bad components, frames, arms)."""


class ConfigError(ForceSkillsError):
    """A bad parameter: unknown key, wrong unit, out-of-range value."""
