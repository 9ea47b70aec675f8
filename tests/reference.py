"""Plain-NumPy reference quaternion maths for the tests (scalar first, Hamilton product).

Deliberately independent of imuflow's Rust core, so that tests of the filters and of the
simulator compare against equations written out here rather than against the code under test.
"""

from __future__ import annotations

import numpy as np


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of two single quaternions."""
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def qexp(v: np.ndarray) -> np.ndarray:
    """The quaternion of the rotation vector ``v`` (rad)."""
    t = np.linalg.norm(v)
    if t == 0:
        return np.array([1.0, 0, 0, 0])
    return np.concatenate([[np.cos(t / 2)], np.sin(t / 2) * v / t])


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q ⊗ v ⊗ q*`` for one unit quaternion and one vector."""
    return qmul(qmul(q, np.concatenate([[0.0], v])), q * [1, -1, -1, -1])[1:]


def strapdown(q0: np.ndarray, gyr: np.ndarray, rate: float) -> np.ndarray:
    """``q_{k+1} = q_k ⊗ exp(ω_k δt)``; row k is the orientation before sample k's rate acts."""
    out = np.empty((len(gyr), 4))
    q = np.asarray(q0, dtype=float).copy()
    for k, w in enumerate(gyr):
        out[k] = q
        q = qmul(q, qexp(w / rate))
    return out
