"""The package's compiled kernels (numba): prepared before a control loop runs, and counted.

A kernel's first call with new argument types compiles it, or loads it from numba's cache:
2-10 ms a kernel from the cache, up to a second without one. Inside a control loop that is a
missed period on a robot: an EGM link that does not hear from the PC for 50 ms, a Franka whose
1 ms deadline passed (``docs/realtime.md``). So the objects that call kernels in a loop prepare
them when they are built (:func:`prepare`, or a warm-up call on dummy data), and the executor
counts what still compiled inside its loop (:func:`specializations`): a run's report shows the
count (``controller.kernels_compiled_in_loop``) and a test holds it at zero.
"""

from __future__ import annotations

import sys
from typing import Any

import numba
from numba.core.dispatcher import Dispatcher

__all__ = ["prepare", "specializations"]


def prepare(kernel: Any, *args: Any) -> None:
    """Compile ``kernel`` for the numba types of ``args`` (from numba's cache when it holds them)
    without running it: pass the arrays and scalars the loop will pass, or others of the same
    dtype, dimension, layout and writability (numba compiles one specialization per such type)."""
    kernel.compile(tuple(numba.typeof(a) for a in args))


def specializations(prefix: str = "forceskills.") -> int:
    """How many compiled specializations the kernels of the modules named ``prefix``… that are
    imported hold in this process: the difference across a loop is what compiled inside it."""
    seen: dict[int, Dispatcher] = {}  # a kernel imported by another module counts once
    for name, mod in list(sys.modules.items()):
        if mod is None or not name.startswith(prefix):
            continue
        for obj in list(vars(mod).values()):
            if isinstance(obj, Dispatcher):
                seen[id(obj)] = obj
    return sum(len(d.overloads) for d in seen.values())
