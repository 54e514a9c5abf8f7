"""Admittance filter (13)-(15), modified references (33d-e), (36), and update (35).

Per compliant component, with filter velocity state Δẋ_k and wrench µ_k:

    Δẍ_k  = M⁻¹ (µ_k − D Δẋ_k)                                      (13)
    x̃_{k+1} = x_gen_{k+1} + Ts Δẋ_k + ½ Ts² Δẍ_k                    (33d)
    ẋ̃_{k+1} = ẋ_gen_{k+1} + Δẋ_k + Ts Δẍ_k                          (33e)
    Δẋ_{k+1} = ẋ_{k+1} − ẋ_gen_{k+1}                                 (35)

(33d) adds only the increment of (15): the generator is re-seeded from the
measured position, which already holds every past displacement, so (A.3)'s
Δx_k would count them twice. The generator's velocity seed is the measured
velocity minus Δẋ_k, for the same reason. (35) re-measures the filter state
from the achieved (predicted) velocity, so a constraint that stops the
motion also stops the filter (no wind-up). ``docs/admittance.md`` has the
derivation and the resulting stability region.
"""

from __future__ import annotations

import numpy as np


class AdmittanceFilter:
    """Filter states for ``m`` components; inactive components carry M = ∞ (no effect)."""

    def __init__(self, m: int) -> None:
        self.m = m
        self.active = np.zeros(m, dtype=bool)
        self.mass = np.ones(m)
        self.damping = np.zeros(m)
        self.dxdot = np.zeros(m)  # Δẋ_k
        self.dxddot = np.zeros(m)  # Δẍ_k
        self._inactive = np.ones(m, dtype=bool)
        self._any = False
        self._tmp = np.zeros(m)

    def configure(self, i: int, mass: float | None, damping: float | None) -> None:
        """Turn component i compliant (mass, damping) or not (None). Switching
        a component off drops its displacement velocity: the generator, seeded
        from the measured state, takes the motion over."""
        if mass is None:
            if self.active[i]:
                self.active[i] = False
                self.dxdot[i] = 0.0
                self.dxddot[i] = 0.0
        else:
            if not self.active[i]:
                self.dxdot[i] = 0.0
            self.active[i] = True
            self.mass[i] = mass
            self.damping[i] = damping if damping is not None else 0.0
        np.logical_not(self.active, out=self._inactive)
        self._any = bool(self.active.any())

    def modified_references(self, x_gen: np.ndarray, v_gen: np.ndarray, mu: np.ndarray, ts: float,
                            x_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """(13), (33d), (33e): fill x̃, ẋ̃ (inactive components: x_gen, ẋ_gen)."""
        a, t = self.dxddot, self._tmp
        if not self._any and not np.count_nonzero(self.dxdot):  # nothing compliant: the generator's references
            a[:] = 0.0
            x_ref[:] = x_gen
            v_ref[:] = v_gen
            return
        np.multiply(self.damping, self.dxdot, out=t)
        np.subtract(mu, t, out=a)
        a /= self.mass
        np.copyto(a, 0.0, where=self._inactive)
        np.multiply(ts, self.dxdot, out=t)
        np.add(x_gen, t, out=x_ref)
        np.multiply(0.5 * ts * ts, a, out=t)
        x_ref += t
        np.add(v_gen, self.dxdot, out=v_ref)
        np.multiply(ts, a, out=t)
        v_ref += t

    def update(self, v_next: np.ndarray, v_gen: np.ndarray) -> None:
        """(35): re-measure Δẋ from the achieved velocity."""
        if not self._any:
            self.dxdot[:] = 0.0
            return
        np.subtract(v_next, v_gen, out=self.dxdot)
        np.copyto(self.dxdot, 0.0, where=self._inactive)
