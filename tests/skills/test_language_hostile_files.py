"""Hostile ``.task`` files: each is refused in one line, exit 2, within 5 s and 500 MB
(issue 16, "Inputs" and "Must show").

The files are built in temporary directories (a 50 MB file is sparse). Each case
runs ``forceskills check`` in a child process whose wall time and peak memory
(``wait4``) are bounded as the limits of a refusal, generously; a child that
does not end is killed after 60 s and the case fails. The in-process tests
below check the same limits deterministically (a spent budget, the error cap,
the include limits, locations far into a file).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest

from forceskills.cli import main
from forceskills.skills.checker import Checker
from forceskills.skills.checker.limits import (
    MAX_ERRORS,
    MAX_FILE_BYTES,
    MAX_INCLUDE_DEPTH,
    MAX_INCLUDED_FILES,
)
from forceskills.skills.language import check_file

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="FIFOs, devices and wait4 are POSIX")

WALL_S = 5.0
RSS_MB = 500.0
OK_STATE = "state a:\n    Wait 1 s\nsuccess done\n"
DENSE = ("state s{i}:\n    MoveAlong z [10 mm/s] - Compliant x y [M = 0.2 kg, D = 15 Ns/m]\n"
         "    until |Fz| >= 1 N\n")


def _run_check(path: Path, tmp: Path) -> tuple[int, str, float, float]:
    """(exit code, stderr, wall s, peak RSS MB) of ``forceskills check path`` in a child process."""
    err = tmp / "stderr.txt"
    status_file = tmp / "status.txt"
    # the child's own peak (VmHWM of its address space after exec): wait4's ru_maxrss also counts the
    # pages of the (large) test process the child was forked from, before its exec
    code = ("import atexit, sys\n"
            "def _hwm():\n"
            "    try:\n"
            f"        open({str(status_file)!r}, 'w').write(open('/proc/self/status').read())\n"
            "    except OSError:\n"
            "        pass\n"
            "atexit.register(_hwm)\n"
            "from forceskills.cli import main; sys.exit(main(sys.argv[1:]))")
    with open(err, "wb") as fe:
        t0 = time.perf_counter()
        child = subprocess.Popen([sys.executable, "-c", code, "check", str(path)], stdout=subprocess.DEVNULL,
                                 stderr=fe)
        while True:  # wait4: this child's own peak memory
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid == child.pid:
                break
            if time.perf_counter() - t0 > 60.0:
                child.kill()
                child.wait()
                pytest.fail(f"forceskills check {path.name} did not end within 60 s")
            time.sleep(0.01)
        wall = time.perf_counter() - t0
    child.returncode = os.waitstatus_to_exitcode(status)
    rss_mb = usage.ru_maxrss / (2**20 if sys.platform == "darwin" else 1024.0)
    if status_file.exists():
        for line in status_file.read_text().splitlines():
            if line.startswith("VmHWM:"):
                rss_mb = float(line.split()[1]) / 1024.0
    return child.returncode, err.read_text(), wall, rss_mb


def _fifo(d: Path) -> Path:
    os.mkfifo(d / "fifo.task")
    return d / "fifo.task"


def _zero(d: Path) -> Path:
    (d / "zero.task").symlink_to("/dev/zero")
    return d / "zero.task"


def _directory(d: Path) -> Path:
    (d / "dir.task").mkdir()
    return d / "dir.task"


def _include_fifo(d: Path) -> Path:
    os.mkfifo(d / "pipe.task")
    (d / "main.task").write_text('include "pipe.task"\n' + OK_STATE)
    return d / "main.task"


def _include_zero(d: Path) -> Path:
    (d / "zero.task").symlink_to("/dev/zero")
    (d / "main.task").write_text('include "zero.task"\n' + OK_STATE)
    return d / "main.task"


def _sparse_50mb(d: Path) -> Path:
    p = d / "big.task"
    with open(p, "wb") as fh:
        fh.truncate(50 << 20)
    return p


def _include_50mb(d: Path) -> Path:
    with open(d / "big.task", "wb") as fh:
        fh.truncate(50 << 20)
    (d / "main.task").write_text('include "big.task"\n' + OK_STATE)
    return d / "main.task"


def _dense_1mib(d: Path) -> Path:
    """A valid-looking program just under the size limit: it reaches the time budget."""
    n = MAX_FILE_BYTES // len(DENSE.format(i=99999)) + 1
    text = ("program p\n" + "".join(DENSE.format(i=i) for i in range(n)))[: MAX_FILE_BYTES - 200]
    p = d / "dense.task"
    p.write_text(text[: text.rfind("state ")] + "success done\n")
    assert p.stat().st_size <= MAX_FILE_BYTES
    return p


def _one_big_declaration(d: Path) -> Path:
    line = "    if |Fz| >= 1 N goto done\n"
    n = (MAX_FILE_BYTES - 200) // len(line)
    p = d / "one.task"
    p.write_text("state a:\n    MoveAlong z [10 mm/s]\n" + line * n + "success done\n")
    return p


def _deep_parentheses(d: Path) -> Path:
    n = 200_000
    p = d / "parens.task"
    p.write_text("state a:\n    Wait 1 s\n    until " + "(" * n + "time > 1 s" + ")" * n + "\nsuccess done\n")
    return p


def _backtracking_comment(d: Path) -> Path:
    """A long '####' line before the first declaration (exponential for a nested-quantifier regex)."""
    p = d / "hashes.task"
    p.write_text("#" * 4000 + "\nX\n" + OK_STATE)
    return p


def _include_chain(d: Path) -> Path:
    n = MAX_INCLUDE_DEPTH + 5
    for i in range(n):
        (d / f"c{i}.task").write_text(f'include "c{i + 1}.task"\nparams p{i} {{ v = 1 mm/s }}\n')
    (d / f"c{n}.task").write_text("params last { v = 1 mm/s }\n")
    (d / "main.task").write_text('include "c0.task"\n' + OK_STATE)
    return d / "main.task"


def _many_includes(d: Path) -> Path:
    n = MAX_INCLUDED_FILES + 20
    for i in range(n):
        (d / f"l{i}.task").write_text(f"params q{i} {{ v = 1 mm/s }}\n")
    (d / "main.task").write_text("".join(f'include "l{i}.task"\n' for i in range(n)) + OK_STATE)
    return d / "main.task"


CASES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "fifo": (_fifo, "cannot read file: not a regular file: a FIFO"),
    "symlink to /dev/zero": (_zero, "cannot read file: not a regular file: a symlink to '/dev/zero', "
                                    "a character device"),
    "directory": (_directory, "cannot read file: not a regular file: a directory"),
    "include of a fifo": (_include_fifo, "cannot include 'pipe.task': not a regular file: a FIFO"),
    "include of /dev/zero": (_include_zero, "cannot include 'zero.task': not a regular file: a symlink"),
    "50 MB file": (_sparse_50mb, "cannot read file: too large: 52428800 bytes, more than 1048576 bytes"),
    "include of a 50 MB file": (_include_50mb, "cannot include 'big.task': too large"),
    "1 MiB of dense states": (_dense_1mib, "checking stopped: it takes longer than its time budget"),
    "one 1 MiB declaration": (_one_big_declaration, "checking stopped: it takes longer than its time budget"),
    "deep parentheses": (_deep_parentheses, "checking stopped"),
    "include chain": (_include_chain, f"includes nested too deeply: 'c{MAX_INCLUDE_DEPTH}.task' would be at "
                                      f"depth {MAX_INCLUDE_DEPTH + 1}"),
    "too many includes": (_many_includes, f"too many included files: 'l{MAX_INCLUDED_FILES}.task' would be "
                                          f"number {MAX_INCLUDED_FILES + 1}"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_file_is_one_line_exit_2_within_5_s_and_500_mb(case: str, tmp_path: Path) -> None:
    make, needle = CASES[case]
    work = tmp_path / "w"
    work.mkdir()
    path = make(work)
    rc, err, wall, rss = _run_check(path, tmp_path)
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert wall < WALL_S, f"{case}: {wall:.2f} s"
    assert rss < RSS_MB, f"{case}: {rss:.0f} MB"
    print(f"{case}: {wall:.2f} s, {rss:.0f} MB")


def test_a_long_comment_line_is_parsed_in_linear_time(tmp_path: Path) -> None:
    path = _backtracking_comment(tmp_path)
    rc, err, wall, _ = _run_check(path, tmp_path)
    assert rc == 2 and err.strip().splitlines() == [f"{path}:2:1: syntax error: unexpected name 'X'; "
                                                     "expected a new declaration"], err
    assert wall < WALL_S


# ------------------------------------------------------------- in process
def test_a_spent_budget_is_the_only_diagnostic() -> None:
    ch = Checker("t.task", time_budget_s=0.0)
    assert ch.check_text("state a:\n    Wait ⟪ 1 s\n" + OK_STATE) is None
    (d,) = ch.diagnostics()
    assert d.message.startswith("checking stopped: it takes longer than its time budget of 0 s")


def test_checking_stops_after_the_error_cap(tmp_path: Path) -> None:
    p = tmp_path / "many.task"
    p.write_text("state a\n" * (3 * MAX_ERRORS))
    diags = check_file(p)
    assert len(diags) == MAX_ERRORS + 1
    assert all(d.message.startswith("syntax error") for d in diags[:-1])
    assert diags[-1].message == f"too many errors: checking stopped after {MAX_ERRORS} (fix these first)"


def test_include_limits_report_once_at_the_include(tmp_path: Path) -> None:
    diags = check_file(_many_includes(tmp_path))
    assert [(d.line, d.col) for d in diags] == [(MAX_INCLUDED_FILES + 1, 9)]
    chain = tmp_path / "chain"
    chain.mkdir()
    (d,) = check_file(_include_chain(chain))
    assert d.file.endswith(f"c{MAX_INCLUDE_DEPTH - 1}.task") and (d.line, d.col) == (1, 9)


def test_a_refused_include_does_not_cascade(tmp_path: Path) -> None:
    (tmp_path / "dir.task").mkdir()
    (tmp_path / "main.task").write_text('include "dir.task"\nstate a:\n    MoveAlong z [lib.speed]\n'
                                        "    until |Fz| > 1 N\nsuccess done\n")
    (d,) = check_file(tmp_path / "main.task")
    assert d.message == "cannot include 'dir.task': not a regular file: a directory"


def test_an_include_path_with_a_nul_character_is_a_located_error(tmp_path: Path) -> None:
    """Found by the mutation fuzz: the OS cannot name such a file, and the checker said "internal error"."""
    (tmp_path / "main.task").write_text('include "lib\0.task"\n' + OK_STATE)
    (d,) = check_file(tmp_path / "main.task")
    assert (d.line, d.col) == (1, 9) and d.message == "cannot include 'lib\\x00.task': a path has no NUL character"


def test_locations_far_into_a_file_are_exact() -> None:
    states = "".join(DENSE.format(i=i) for i in range(500))
    text = "program p\n" + states + "state bad:\n    MoveAlong z [1 N]\n    until |Fz| > 1 N\nsuccess done\n"
    ch = Checker("t.task", time_budget_s=None)
    ch.check_text(text)
    at = text.index("1 N]")
    line, col = text.count("\n", 0, at) + 1, at - text.rfind("\n", 0, at)
    assert [(d.line, d.col, d.message[:11]) for d in ch.diagnostics()] == [(line, col, "wrong unit:")]


def test_the_cli_time_budget_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "ok.task"
    p.write_text(OK_STATE)
    assert main(["check", "--time-budget", "5", str(p)]) == 0
    assert main(["check", "--time-budget", "0", str(p)]) == 2
    assert "--time-budget must be a positive number" in capsys.readouterr().err
