"""Checking a number from a user or a configuration: one check, one message, for every layer.

It lives at the top level (it imports only NumPy and the error types) so that a driver's or a fake
controller's configuration can use it without importing the controller.
"""

from __future__ import annotations

import math

import numpy as np

from forceskills.errors import ConfigError


def check_number(what: str, value: object, *, lo: float = -math.inf, lo_open: bool = False,
                 hi: float | None = None) -> float:
    """``value`` as a finite float (a bool is not a number) not below ``lo``
    (``lo_open``: above it) and, with ``hi``, not above it; ConfigError naming ``what`` otherwise
    (with ``hi``, one message for every failure: ``WHAT must be a number in [lo, hi], got V``). A
    NaN compares false with everything, so every check here is written to fail on it."""
    if hi is not None:
        ok = (isinstance(value, (int, float, np.number)) and not isinstance(value, (bool, np.bool_))
              and (lo < value if lo_open else lo <= value) and value <= hi)  # type: ignore[operator]
        if not ok:
            raise ConfigError(f"{what} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {value!r}")
        return float(value)  # type: ignore[arg-type]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ConfigError(f"{what} must be a number, got {value!r}")
    v = float(value)  # type: ignore[arg-type]
    if not math.isfinite(v):
        raise ConfigError(f"{what} must be finite, got {v}")
    if (lo_open and not v > lo) or (not lo_open and not v >= lo):
        raise ConfigError(f"{what} must be {'positive' if lo == 0 and lo_open else f'>= {lo:g}'}, got {v:g}")
    return v
