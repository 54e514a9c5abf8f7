"""forceskills.compiled: a kernel prepared before a loop compiles there and not in the loop; the count."""

from __future__ import annotations

import sys
import types

import numpy as np
from numba import njit

from forceskills.compiled import prepare, specializations


def _kernel():
    @njit(cache=False)
    def add_one(a: np.ndarray, k: int) -> None:  # pragma: no cover - compiled
        for i in range(a.shape[0]):
            a[i] += k

    return add_one


def test_prepare_compiles_for_the_arguments_types_without_running_the_kernel() -> None:
    f = _kernel()
    a = np.zeros(3)
    prepare(f, a, 2)
    assert np.all(a == 0.0)  # not run
    assert len(f.overloads) == 1
    f(np.ones(5), 7)  # the same types, another size and values: nothing new to compile
    assert len(f.overloads) == 1


def test_a_call_with_other_types_than_prepared_compiles_again() -> None:
    """What a stale prepare looks like: a float where an int was prepared, float32 where float64 was."""
    f = _kernel()
    prepare(f, np.zeros(3), 2)
    f(np.zeros(3), 2.0)
    assert len(f.overloads) == 2
    f(np.zeros(3, dtype=np.float32), 2)
    assert len(f.overloads) == 3


def test_specializations_counts_each_kernel_once_over_the_modules_that_hold_it(monkeypatch) -> None:
    f, g = _kernel(), _kernel()
    prepare(f, np.zeros(1), 1)
    prepare(f, np.zeros((1,), dtype=np.float32), 1)
    prepare(g, np.zeros(1), 1)
    a, b, other = (types.ModuleType(n) for n in ("fs_test_a", "fs_test_a.b", "elsewhere"))
    a.f, a.g, b.f, other.g = f, g, f, g  # b imports f from a; "elsewhere" is outside the prefix
    for m in (a, b, other):
        monkeypatch.setitem(sys.modules, m.__name__, m)
    assert specializations("fs_test_a") == 3
    f(np.zeros(2, dtype=np.int64), 1)
    assert specializations("fs_test_a") == 4
    assert specializations("fs_test_nothing") == 0
