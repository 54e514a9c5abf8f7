"""Bounded cycle-time statistics: a program may run for hours.

:class:`CycleTimes` keeps exact running figures (count, mean, max, the
number of cycles over a budget) and the most recent ``capacity`` samples in
a preallocated ring buffer, from which the percentiles are taken. Recording
a sample allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np


class CycleTimes:
    """Durations (s) of a loop's cycles: exact count/mean/max/overruns, percentiles over the last ``capacity``."""

    def __init__(self, capacity: int = 100_000, budget_s: float = math.inf) -> None:
        if capacity < 1:
            raise ValueError("capacity must be >= 1")
        self.capacity = int(capacity)
        self.budget_s = float(budget_s)
        # written now, not on first use: np.zeros' pages are mapped lazily, so the loop took their page
        # faults as it filled the buffer (and a 100 000-sample buffer grew RSS by 0.7 MB over a run)
        self._buf = np.full(self.capacity, 0.0)
        self.count = 0
        self.total = 0.0
        self.max = 0.0
        #: cycles longer than ``budget_s``
        self.overruns = 0

    def add(self, dt: float) -> None:
        self._buf[self.count % self.capacity] = dt
        self.count += 1
        self.total += dt
        if dt > self.max:
            self.max = dt
        if dt > self.budget_s:
            self.overruns += 1

    def __len__(self) -> int:
        return self.count

    def samples(self) -> np.ndarray:
        """The retained samples, oldest first (a copy)."""
        n = min(self.count, self.capacity)
        if self.count <= self.capacity:
            return self._buf[:n].copy()
        k = self.count % self.capacity
        return np.concatenate([self._buf[k:], self._buf[:k]])

    def stats_us(self) -> dict[str, float]:
        """median, p99, p99.9 (over the retained samples), max and mean (over all), in µs."""
        if self.count == 0:
            return {"median": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "mean": 0.0}
        us = self.samples() * 1e6
        return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
                "p999": float(np.percentile(us, 99.9)), "max": self.max * 1e6,
                "mean": self.total / self.count * 1e6}
