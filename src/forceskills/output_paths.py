"""Output files checked before a long job starts (a run, a bench, a campaign): a name that cannot be
written fails at once, in one line (:class:`~forceskills.errors.ConfigError`), not with a traceback
after the work, and not by silently writing somewhere else."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from forceskills.errors import ConfigError


def shown(path: object) -> str:
    """A path for a one-line message: quoted, control characters escaped."""
    text = str(path)
    return f"'{text}'" if text.isprintable() else repr(text)


def check_writable(flag: str, path: str | Path) -> Path:
    """The absolute path of an output file that can be written, or ConfigError saying why not: an
    empty name, a directory, a missing or unwritable directory, an existing file that is not a regular
    writable file, a name the system refuses (too long, a NUL byte)."""
    return _checked(flag, str(path), None)


def check_path(flag: str, path: str, extensions: tuple[str, ...]) -> Path:
    """:func:`check_writable`, and the name's extension (any case) is one of ``extensions``."""
    return _checked(flag, path, extensions)


def _checked(flag: str, path: str, extensions: tuple[str, ...] | None) -> Path:
    if not path:
        raise ConfigError(f"{flag}: empty file name")
    try:
        return _check(flag, path, extensions)
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte, ...
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(f"{flag}: cannot use the path {shown(path)}: {reason}") from None


def _check(flag: str, path: str, extensions: tuple[str, ...] | None) -> Path:
    p = Path(path)
    if path.endswith(("/", os.sep)) or p.is_dir():
        raise ConfigError(f"{flag}: {shown(path)} is a directory, not a file")
    if extensions is not None and p.suffix.lower() not in extensions:
        got = shown(p.suffix) if p.suffix else "no extension"
        raise ConfigError(f"{flag}: {got} is not a known extension for this output; use one of "
                          f"{', '.join(extensions)}")
    parent = p.resolve().parent
    if not parent.is_dir():
        raise ConfigError(f"{flag}: directory {shown(parent)} does not exist")
    if p.exists():
        if not p.is_file():
            raise ConfigError(f"{flag}: {shown(path)} exists and is not a regular file")
        if not os.access(p, os.W_OK):
            raise ConfigError(f"{flag}: {shown(path)} exists and is not writable")
    else:
        try:
            with tempfile.TemporaryFile(dir=parent):
                pass
        except OSError as exc:
            raise ConfigError(f"{flag}: cannot write in {shown(parent)}: {exc.strerror or exc}") from None
        # a Python whose is_dir/exists swallow ENAMETOOLONG would let a name too long through
        if len(p.name.encode()) > os.pathconf(parent, "PC_NAME_MAX"):
            raise ConfigError(f"{flag}: cannot use the path {shown(path)}: File name too long")
    return p.resolve()
