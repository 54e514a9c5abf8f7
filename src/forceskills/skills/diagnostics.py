"""Located error messages of the task language (``FILE:LINE:COL: message``).

The checker collects *every* error of a program before anything moves (issue
contract: ``forceskills check`` prints them all, never a traceback). A
:class:`ProgramError` carries them; it is a
:class:`~forceskills.errors.ForceSkillsError`, so the CLI turns it into exit
code 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from forceskills.errors import ForceSkillsError


@dataclass(frozen=True, order=True)
class Diagnostic:
    """One error at a place in a file (1-based line and column; ``file`` None
    for programs built with the Python API)."""

    file: str | None
    line: int
    col: int
    message: str

    def __str__(self) -> str:
        if self.file is None:
            return self.message
        return f"{self.file}:{self.line}:{self.col}: {self.message}"


class ProgramError(ForceSkillsError):
    """An invalid program; ``errors`` lists every diagnostic found."""

    def __init__(self, errors: Iterable[Diagnostic]) -> None:
        self.errors: list[Diagnostic] = list(errors)
        n = len(self.errors)
        head = str(self.errors[0]) if self.errors else "invalid program"
        more = f" (and {n - 1} more error{'s' if n > 2 else ''})" if n > 1 else ""
        super().__init__(head + more)

    def report(self) -> str:
        """Every diagnostic, one per line."""
        return "\n".join(str(d) for d in self.errors)


class BindError(ForceSkillsError):
    """A program that does not fit a controller (an axis it does not have, ...)."""


__all__ = ["BindError", "Diagnostic", "ProgramError"]
