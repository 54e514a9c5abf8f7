"""What produced a report: this package's version and commit, Python, and the numeric libraries'
versions. A stored report whose numbers no longer come back says with which code and packages
they did (``docs/campaigns.md``, "The real campaigns": a pipette trial moved in the 5th digit
between two stops, and nothing said what had changed).

Computed once per process (:func:`software`); the git commit is read only when the package runs
from its own git checkout (``src/forceskills`` of the repository, ``git`` on the PATH, 2 s at
most per call), else it is ``None``.
"""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

#: the distributions whose versions can change a run's numbers (``pin`` is Pinocchio's wheel)
DISTRIBUTIONS = ("numpy", "scipy", "mujoco", "pin", "daqp", "ruckig", "numba")


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git(args: list[str], where: Path) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True, timeout=2.0,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.cache
def software() -> dict[str, Any]:
    """``{"forceskills", "commit", "modified", "python", "machine", <distribution>: version...}``:
    ``commit`` the checkout's HEAD (None outside a git checkout), ``modified`` whether tracked files
    differ from it (None when unknown)."""
    from forceskills import __version__

    src = Path(__file__).resolve().parent
    top = _git(["rev-parse", "--show-toplevel"], src)
    # this package's own checkout only (an installed copy inside some other repository has none)
    ours = top is not None and (Path(top) / "src" / "forceskills").resolve() == src
    commit = _git(["rev-parse", "HEAD"], src) if ours else None
    status = _git(["status", "--porcelain", "--untracked-files=no"], src) if commit else None
    out: dict[str, Any] = {"forceskills": __version__, "commit": commit,
                           "modified": None if status is None else bool(status),
                           "python": platform.python_version(), "machine": platform.machine()}
    out.update({d: _version(d) for d in DISTRIBUTIONS})
    return out
