"""Where a loop's time goes by library: a py-spy ``--native`` raw profile, each sample's leaf frame.

    py-spy record --native -r 500 -f raw -o run.raw -- python -m forceskills.cli run pipette
    python tools/native_profile.py run.raw [--root Executor._loop] [--part MujocoArmPlant.write ...]

Only samples whose stack contains ``--root`` count. A sample's leaf frame is the code the CPU was
in: a native library (MuJoCo, Pinocchio, Ruckig, DAQP, OpenBLAS, libm), a numba kernel (JIT code has
no library: an address alone), or the glue around them (the interpreter running Python, NumPy's array
and ufunc machinery, the bindings, libc). A leaf called by a library's own code below the last Python
frame (MuJoCo's memcpy in libc) is that library's. The first table is the share of each library; the second,
per ``--part`` (a Python function under the root, counted where it is on the stack), the share of
the loop spent in it and how much of that is the libraries' own work.

Sampling pauses the process, so the run is slower than it is without py-spy; the shares are what
the tool reports, not the wall time. Exit 0, or 2 with one line on bad input.
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
from pathlib import Path

#: leaf libraries (a pattern matched at the name's start) whose time is the work itself; the rest is glue
WORK = {
    r"libmujoco": "MuJoCo (physics)",
    r"libpinocchio": "Pinocchio (kinematics, dynamics)",
    r"ruckig": "Ruckig (trajectory; its pybind11 binding is in the same library)",
    r"(lib)?daqp": "DAQP (QP)",
    r".*openblas": "OpenBLAS (NumPy's matmul, solve)",
    r"libm\.so": "libm (math functions)",
    r"<jit>": "numba kernels (JIT code: no library)",
}


def work_label(lib: str) -> str | None:
    """What a leaf library's work is, or None for glue."""
    return next((v for k, v in WORK.items() if re.match(k, lib)), None)


def classify(leaf: str) -> str:
    """The library of one frame: ``python (interpreter)``, ``daqp``, ``<jit>``, or the shared
    object's short name (a frame with a C source location keeps that location)."""
    m = re.search(r"\(([^()]*)\)$", leaf)
    where = m.group(1) if m else ""
    if re.search(r"\.py:\d+$", where) or where.startswith("<frozen"):
        return "python (interpreter)"
    if leaf.startswith("daqp_"):  # DAQP's C, built with its sources' names instead of its library's
        return "daqp"
    if where in ("", "?") and re.match(r"0x[0-9a-f]+\b", leaf.strip()):
        return "<jit>"
    name = where.split("/")[-1]
    name = re.sub(r"\.cpython-\d+-[^.]*\.so$", "", name)
    name = re.sub(r"\.so(\.[0-9.]+)?$", ".so", name)
    return name or "<unknown>"


def attribute(frames: list[str]) -> str:
    """The library a sample's time belongs to: the named work library nearest the leaf among the
    native frames below the last Python frame (MuJoCo's memset in libc is MuJoCo's), else the leaf's.
    An address without a library above the leaf is not taken for a kernel: numba's dispatcher
    unboxing the arguments (PyArray calls, malloc) sits there, and that is glue."""
    for f in reversed(frames):
        lib = classify(f)
        if lib == "python (interpreter)":
            break
        if lib != "<jit>" and is_work(lib):
            return lib
    return classify(frames[-1])


def is_work(lib: str) -> bool:
    return work_label(lib) is not None


def analyse(lines: list[str], root: str, parts: list[str]) -> tuple[int, collections.Counter[str],
                                                                     dict[str, tuple[int, int]]]:
    """(loop samples, samples per leaf library, per part (samples, of which the libraries' work))."""
    libs: collections.Counter[str] = collections.Counter()
    per_part = {p: [0, 0] for p in parts}
    total = 0
    for line in lines:
        line = line.rstrip()
        if not line:
            continue
        stack, _, count = line.rpartition(" ")
        try:
            n = int(count)
        except ValueError:
            raise ValueError(f"not a py-spy raw line (no sample count at its end): {line[:80]!r}") from None
        if root not in stack:
            continue
        frames = stack.split(";")
        total += n
        lib = attribute(frames)
        libs[lib] += n
        names = {f.split(" (")[0] for f in frames}
        for p in parts:
            if p in names:
                per_part[p][0] += n
                if is_work(lib):
                    per_part[p][1] += n
    return total, libs, {p: (a, b) for p, (a, b) in per_part.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("raw", help="py-spy record --native -f raw output")
    ap.add_argument("--root", default="Executor._loop", help="count only samples under this function")
    ap.add_argument("--part", action="append", default=[], help="a function under the root to split out")
    ap.add_argument("--top", type=int, default=20, help="libraries listed")
    a = ap.parse_args(argv)
    path = Path(a.raw)
    try:
        lines = path.read_text().splitlines()
        total, libs, parts = analyse(lines, a.root, a.part)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        print(f"native_profile: {path}: {exc}", file=sys.stderr)
        return 2
    if total == 0:
        print(f"native_profile: {path}: no sample under {a.root!r}", file=sys.stderr)
        return 2
    work = sum(n for lib, n in libs.items() if is_work(lib))
    print(f"{total} samples under {a.root}; the libraries' own work {100 * work / total:.1f} %, "
          f"glue {100 * (total - work) / total:.1f} %\n")
    print("| leaf | share | |\n| --- | --- | --- |")
    for lib, n in libs.most_common(a.top):
        label = work_label(lib) or "glue"
        print(f"| {lib} | {100 * n / total:.1f} % | {label} |")
    if parts:
        print("\n| part | share of the loop | of which the libraries' work |\n| --- | --- | --- |")
        for p, (n, w) in parts.items():
            print(f"| {p} | {100 * n / total:.1f} % | {100 * w / total:.1f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
