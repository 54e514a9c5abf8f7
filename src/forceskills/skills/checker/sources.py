"""Reading task files and resolving includes, within the limits of :mod:`.limits`.

:func:`read_task_file` reads only regular files (a FIFO would block, a device
such as ``/dev/zero`` never ends, also behind a symlink) of a bounded size,
and never blocks: the file is opened non-blocking and checked again on the
open descriptor, so a file swapped between the check and the open is refused
too. :class:`Includes` resolves ``include "FILE.task"`` relative to the
including file and refuses cycles, too deep nesting and too many files.
"""

from __future__ import annotations

import os
import stat

from forceskills.skills.checker.limits import MAX_FILE_BYTES, MAX_INCLUDE_DEPTH, MAX_INCLUDED_FILES

SUFFIX = ".task"
#: never block on open (a FIFO), never take a terminal, never leak into a child
_OPEN_FLAGS = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
               | getattr(os, "O_CLOEXEC", 0))

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


class SourceError(Exception):
    """A file that is not read; the message says why, in one line."""


def _not_regular(path: str, mode: int) -> SourceError:
    kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
    try:
        target = os.readlink(path) if os.path.islink(path) else None
    except OSError:  # pragma: no cover - raced away
        target = None
    shown = f"a symlink to '{target}', {kind}" if target is not None else kind
    return SourceError(f"not a regular file: {shown}")


def _too_large(limit: int, size: int | None = None) -> SourceError:
    got = f"{size} bytes, more" if size is not None else "more"
    return SourceError(f"too large: {got} than {limit} bytes ({limit / (1 << 20):g} MiB), the limit of a "
                       "task file")


def read_task_file(path: str, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``; SourceError otherwise."""
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise _not_regular(path, st.st_mode)
        if st.st_size > max_bytes:
            raise _too_large(max_bytes, st.st_size)
        fd = os.open(path, _OPEN_FLAGS)
    except OSError as exc:
        raise SourceError(exc.strerror or str(exc)) from None
    except ValueError:  # a NUL in the name
        raise SourceError("a path has no NUL character") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # swapped after the first look
            raise _not_regular(path, st.st_mode)
        parts: list[bytes] = []
        got = 0
        while got <= max_bytes:
            b = os.read(fd, min(1 << 16, max_bytes + 1 - got))
            if not b:
                break
            parts.append(b)
            got += len(b)
    except OSError as exc:
        raise SourceError(exc.strerror or str(exc)) from None
    finally:
        os.close(fd)
    if got > max_bytes:  # grew after the first look
        raise _too_large(max_bytes)
    try:
        return b"".join(parts).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SourceError(f"not UTF-8 text ({exc.reason})") from None


class IncludeRefused(Exception):
    """An include that is not read; the message is the diagnostic at the include ('': already reported)."""


class Includes:
    """The files of one program: the main file, the includes being read (a stack)
    and every file read so far."""

    def __init__(self, main_file: str) -> None:
        key = self.key(main_file)
        self.stack: list[str] = [key]
        self.done: set[str] = {key}
        self.count = 0
        #: the count limit was reported (once: the includes after it are the same problem)
        self.count_refused = False

    @staticmethod
    def key(path: str) -> str:
        return os.path.realpath(path)

    def read(self, path: str, from_file: str) -> tuple[str, str] | None:
        """(full path, text) of ``include "path"`` in ``from_file``; None when that
        file is already included; IncludeRefused with the reason otherwise."""
        if "\0" in path:  # no OS names such a file (os.stat and realpath raise ValueError on it)
            shown = path.replace("\0", "\\x00")
            raise IncludeRefused(f"cannot include '{shown}': a path has no NUL character")
        here = os.path.dirname(from_file)
        full = path if os.path.isabs(path) else os.path.normpath(os.path.join(here, path))
        key = self.key(full)
        if key in self.stack:
            raise IncludeRefused(f"include cycle: '{path}' includes itself (directly or not)")
        if key in self.done:
            return None
        if not path.endswith(SUFFIX):
            raise IncludeRefused(f"included files are task programs ending in {SUFFIX}, got '{path}'")
        if len(self.stack) > MAX_INCLUDE_DEPTH:
            raise IncludeRefused(f"includes nested too deeply: '{path}' would be at depth {len(self.stack)} "
                                 f"(at most {MAX_INCLUDE_DEPTH})")
        if self.count >= MAX_INCLUDED_FILES:
            if self.count_refused:
                raise IncludeRefused("")
            self.count_refused = True
            raise IncludeRefused(f"too many included files: '{path}' would be number {self.count + 1} "
                                 f"(at most {MAX_INCLUDED_FILES})")
        try:
            text = read_task_file(full)
        except SourceError as exc:
            raise IncludeRefused(f"cannot include '{path}': {exc}") from None
        self.done.add(key)
        self.count += 1
        return full, text

    def enter(self, full: str) -> None:
        self.stack.append(self.key(full))

    def leave(self) -> None:
        self.stack.pop()


__all__ = ["SUFFIX", "IncludeRefused", "Includes", "SourceError", "read_task_file"]
