"""Plain-NumPy reference maths for the tests: quaternions (scalar first, Hamilton product) and
the offline smoother.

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


# ----- the offline smoother (imuflow.filters._smooth) --------------------------------------------
#: Largest span, in time constants, of one block of the exponential sums (e^500 stays finite).
BLOCK_TAUS = 500.0


def causal_exp_sum(x: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """``F_n = Σ_{k≤n} exp(−(t_n − t_k)/τ)·x_k`` along the last axis, exact for any sample times.

    Blockwise cumulative sums (each block spans at most ``BLOCK_TAUS`` time constants, so the
    scaled terms stay finite), with each block's last value carried into the next. Rows of a
    C-contiguous ``(k, N)`` array are summed at memory speed."""
    out = np.empty_like(x)
    n = x.shape[-1]
    start = 0
    carry: np.ndarray | None = None
    t_prev = 0.0
    while start < n:
        end = max(int(np.searchsorted(t, t[start] + BLOCK_TAUS * tau, side="right")), start + 1)
        e = np.exp((t[start:end] - t[start]) / tau)
        c = np.cumsum(x[..., start:end] * e, axis=-1)
        c /= e
        if carry is not None:
            c += carry[..., None] * np.exp(-(t[start:end] - t_prev) / tau)
        out[..., start:end] = c
        carry, t_prev, start = c[..., -1], float(t[end - 1]), end
    return out


def two_sided_exp_sum(x: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """``Σ_k exp(−|t_n − t_k|/τ)·x_k`` along the last axis: the forward and the backward sums
    (the sample itself once)."""
    back = causal_exp_sum(np.ascontiguousarray(x[..., ::-1]), -t[::-1], tau)[..., ::-1]
    out = causal_exp_sum(x, t, tau)
    out += back
    out -= x
    return out


def smooth(
    x: np.ndarray, w: np.ndarray, t: np.ndarray, tau: float, order: int = 2, degree: int = 1
) -> np.ndarray:
    """The NumPy implementation that ``imuflow.filters._smooth`` had before it moved to the Rust
    core (``imuflow::smooth``), kept as the reference for it (same arguments and result)."""
    n = len(x)
    xs = np.where(w.reshape((-1,) + (1,) * (x.ndim - 1)) > 0, x, 0.0).reshape(n, -1).T  # (k, N)
    k = xs.shape[0]
    tc = (t - 0.5 * (t[0] + t[-1])) / tau  # centred, in time constants: moments stay well scaled
    rows = [w[None, :], w * xs]
    if degree:
        wt = w * tc
        rows += [wt[None, :], (wt * tc)[None, :], wt * xs]
    m = np.ascontiguousarray(np.concatenate(rows, axis=0))
    for _ in range(order):
        m = two_sided_exp_sum(m, t, tau)
    s0, t0 = m[:1], m[1 : 1 + k]
    with np.errstate(invalid="ignore", divide="ignore"):
        safe0 = np.where(s0 > 0, s0, 1.0)
        mean = np.where(s0 > 0, t0 / safe0, np.nan)
        if not degree:
            out = mean
        else:
            # Moments about each sample's own time: Σ K w (t_k − t_n)^j.
            s1 = m[1 + k : 2 + k] - tc * s0
            s2 = m[2 + k : 3 + k] - 2.0 * tc * m[1 + k : 2 + k] + tc * tc * s0
            t1 = m[3 + k :] - tc * t0
            det = s0 * s2 - s1 * s1
            ok = det > 1e-9 * s0 * np.maximum(s2, 1e-300 * s0)
            line = (s2 * t0 - s1 * t1) / np.where(ok, det, 1.0)
            # Too little spread in time for a slope (a lone sample): the weighted mean.
            out = np.where(ok, line, mean)
    return np.asarray(out.T.reshape(x.shape), np.float64)
