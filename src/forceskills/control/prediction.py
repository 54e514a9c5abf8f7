"""Process model (1), (2), (34) and task-space prediction (4), (9b-c), (33b-c).

Joint double integrator with u = q̈:

    q_{k+1} = q_k + Ts q̇_k + ½ Ts² u_k,   q̇_{k+1} = q̇_k + Ts u_k          (2), (34)

Task prediction, with the leader feed-forward ``drift`` (zero unless the
Jacobian is restricted to the follower's joints):

    x_{k+1} = x_k + Ts (J q̇ + drift) + ½ Ts² (J̇q̇ + J u) = a_p + ½Ts² J u   (4), (33b)
    ẋ_{k+1} = J q̇ + drift + Ts (J̇q̇ + J u)             = a_v + Ts J u      (4), (33c)
"""

from __future__ import annotations

import numpy as np


def integrate(q: np.ndarray, v: np.ndarray, u: np.ndarray, ts: float,
              q_out: np.ndarray | None = None, v_out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The double integrator (2)/(34): (q_{k+1}, q̇_{k+1})."""
    if q_out is None:
        q_out = np.empty_like(q)
    if v_out is None:
        v_out = np.empty_like(v)
    q_out[:] = q + ts * v + 0.5 * ts * ts * u
    v_out[:] = v + ts * u
    return q_out, v_out


def task_prediction_offsets(x: np.ndarray, xdot: np.ndarray, dJdq: np.ndarray, ts: float,
                            a_p: np.ndarray, a_v: np.ndarray) -> None:
    """Fill a_p, a_v of (4): the next task state at u = 0 (xdot = J q̇ + drift)."""
    # (a_v is the scratch of a_p's second term; same operation order, no temporaries)
    np.multiply(ts, xdot, out=a_p)
    np.add(x, a_p, out=a_p)
    np.multiply(0.5 * ts * ts, dJdq, out=a_v)
    a_p += a_v
    np.multiply(ts, dJdq, out=a_v)
    np.add(xdot, a_v, out=a_v)


def predict_task(x: np.ndarray, xdot: np.ndarray, J: np.ndarray, dJdq: np.ndarray, u: np.ndarray,
                 ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(x_{k+1}, ẋ_{k+1}) of (4) for a given u (reference implementation for tests)."""
    Ju = J @ u
    return x + ts * xdot + 0.5 * ts * ts * (dJdq + Ju), xdot + ts * (dJdq + Ju)
