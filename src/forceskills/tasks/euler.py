"""The one Euler-angle convention of the project (``docs/conventions.md``).

Orientation components [φ θ ψ] of a task vector are intrinsic X-Y-Z Euler
angles (the paper's "XY" and "XYZ" Euler angles, (45)-(46)):

    R = Rx(φ) · Ry(θ) · Rz(ψ)

so ψ is a rotation about the *moved* z axis, the follower's own z axis, which
is the screwing axis of the cap rotation (7.1) and the symmetry axis of the
peg (6.1). The angular velocity (in the frame R is expressed in) is

    ω = T(φ, θ) · [φ̇ θ̇ ψ̇]ᵀ,   T = [e_x, Rx(φ) e_y, Rx(φ) Ry(θ) e_z]

with det T = cos θ: the convention is singular at θ = ±90°, far from every
assembly pose (θ near 0). Near it the rates are flagged, never silently wrong.
"""

from __future__ import annotations

import math

import numpy as np

#: |cos θ| below this is reported as an Euler singularity (θ within ~0.57° of ±90°).
SINGULARITY_COS = 1e-2


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rx(φ)·Ry(θ)·Rz(ψ)."""
    return rot_x(phi) @ rot_y(theta) @ rot_z(psi)


def matrix_to_euler(R: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """[φ, θ, ψ] of R = Rx(φ)·Ry(θ)·Rz(ψ), with θ in [-π/2, π/2], φ, ψ in (-π, π]."""
    if out is None:
        out = np.empty(3)
    r02 = min(1.0, max(-1.0, R[0, 2]))
    out[0] = math.atan2(-R[1, 2], R[2, 2])
    out[1] = math.asin(r02)
    out[2] = math.atan2(-R[0, 1], R[0, 0])
    return out


def rate_matrix(phi: float, theta: float, out: np.ndarray | None = None) -> np.ndarray:
    """T(φ, θ) with ω = T·[φ̇ θ̇ ψ̇]."""
    if out is None:
        out = np.empty((3, 3))
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, st
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cf, -sf * ct
    out[2, 0], out[2, 1], out[2, 2] = 0.0, sf, cf * ct
    return out


def rate_matrix_inverse(phi: float, theta: float, out: np.ndarray | None = None) -> np.ndarray:
    """T(φ, θ)⁻¹ (closed form, det T = cos θ); the caller checks the singularity."""
    if out is None:
        out = np.empty((3, 3))
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    if abs(ct) < 1e-12:
        ct = math.copysign(1e-12, ct if ct != 0.0 else 1.0)
    out[0, 0], out[0, 1], out[0, 2] = 1.0, sf * st / ct, -cf * st / ct
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cf, sf
    out[2, 0], out[2, 1], out[2, 2] = 0.0, -sf / ct, cf / ct
    return out


def rate_matrix_dot(phi: float, theta: float, dphi: float, dtheta: float,
                    out: np.ndarray | None = None) -> np.ndarray:
    """Ṫ = ∂T/∂φ·φ̇ + ∂T/∂θ·θ̇ (needed for the Euler part of J̇q̇)."""
    if out is None:
        out = np.empty((3, 3))
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    out[0, 0], out[0, 1], out[0, 2] = 0.0, 0.0, ct * dtheta
    out[1, 0], out[1, 1], out[1, 2] = 0.0, -sf * dphi, -cf * ct * dphi + sf * st * dtheta
    out[2, 0], out[2, 1], out[2, 2] = 0.0, cf * dphi, -sf * ct * dphi - cf * st * dtheta
    return out


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-π, π]."""
    return math.atan2(math.sin(a), math.cos(a))
