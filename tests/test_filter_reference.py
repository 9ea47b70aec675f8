"""Every orientation filter, sample by sample, against a plain-NumPy transcription of its
published equations (the practice of vqf's ``test_implementation_comparison.py``).

Each ``ref_*`` function below is a short loop written from the paper, in our conventions (ENU,
scalar-first Hamilton quaternions, ``q`` maps sensor → global, the accelerometer reads +g along
up at rest), with the implementation's documented deviations from the paper mirrored and named
in a comment. They share only the quaternion maths of ``tests/reference.py`` and the driver
rules of ``imuflow.filters`` (first usable sample initialises, a NaN gyroscope row holds, a
NaN accelerometer or magnetometer row skips only that correction, ``q0`` is the first output).

Inputs: simulated MEMS recordings (``imuflow.simulate``, ENU and NED; output also in NWU, from
``q0``), a magnetic disturbance, and hand-built ones: a constant rotation, rest with a gyroscope
bias, NaN and zero rows, jittered timestamps with a gap, per-sample ``dt``; each 6D and 9D.

Tolerance: the filters contract (corrections pull every estimate towards the measurements), so
the rounding differences of two equal computations (~1e-16 per operation) do not grow along a
recording: the largest difference found is 7e-13. 1e-10 on the quaternion components leaves a
wide margin over rounding, while changing one gain of a reference by 0.2 % already shows as
4e-7 to 7e-5. Quaternions are compared sign-invariantly (``q`` and ``−q`` are one rotation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from reference import (
    gain,
    qconj,
    qdist,
    qexp,
    qmatrix,
    qmul,
    qrot,
    quat_from_matrix,
    quat_from_zyx,
    qunit,
    tilt_quat,
    triad_enu,
    wrap,
)

from imuflow import filters
from imuflow import simulate as sim
from imuflow.errors import ImuflowError

#: Quaternion tolerance, see the module docstring.
TOL = 1e-10
DEG = np.pi / 180.0
EZ = np.array([0.0, 0.0, 1.0])
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])

#: ENU → frame as rotation matrices of the axes (v_frame = C v_ENU), from the frames' definitions:
#: NED = (north, east, down), NWU = (north, west, up).
FRAME_C = {
    "ENU": np.eye(3),
    "NED": np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]]),
    "NWU": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
}


# ----- driver rules shared by the references ---------------------------------------------------
def finite(v: np.ndarray) -> bool:
    return bool(np.isfinite(v).all())


def usable(v: np.ndarray | None) -> bool:
    """A reading that can correct: finite and not all zero."""
    return v is not None and finite(v) and bool(np.any(v != 0))


def first_orientation(acc: np.ndarray, mag: np.ndarray | None) -> tuple[np.ndarray, bool] | None:
    """The initial orientation from one sample (TRIAD, or the tilt alone without a usable field):
    ``(q, with_mag)``, or ``None`` while the accelerometer is missing or zero."""
    if not (finite(acc) and np.linalg.norm(acc) > 0):
        return None
    if mag is not None and finite(mag):
        q = triad_enu(acc, mag)
        if q is not None:
            return q, True
    return tilt_quat(acc), False


def spacing(n: int, time: dict[str, Any]) -> np.ndarray:
    """The time since the previous sample, per sample, as ``imuflow.filters`` derives it; the
    first sample of a timestamped run takes the next interval (it only initialises)."""
    if "rate" in time:
        return np.full(n, 1.0 / time["rate"])
    if "timestamps" in time:
        t = np.asarray(time["timestamps"], dtype=float)
        d = np.empty(n)
        d[1:] = np.diff(t)
        d[0] = d[1]
        return d
    return np.broadcast_to(np.asarray(time["dt"], dtype=float), (n,)).copy()


def to_frame(q_enu: np.ndarray, frame: str) -> np.ndarray:
    """Quaternions sensor → ENU expressed sensor → ``frame``."""
    c = quat_from_matrix(FRAME_C[frame])
    return np.array([qmul(c, q) for q in q_enu])


def from_frame(q: np.ndarray, frame: str) -> np.ndarray:
    return qmul(qconj(quat_from_matrix(FRAME_C[frame])), q)


# ----- test inputs -----------------------------------------------------------------------------
@dataclass
class Case:
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray
    time: dict[str, Any]
    frame: str = "ENU"
    q0: np.ndarray | None = None  # in `frame`
    truth: np.ndarray | None = field(default=None, repr=False)


def simulated(seed: int, frame: str = "ENU", seconds: float = 8.0, **errors: Any) -> Case:
    motion = sim.random_motion(seconds, 100.0, seed=seed, peak_rate=2.0, peak_acc=3.0)
    rec = sim.simulate(motion, sim.ImuErrors(**errors), seed=seed, frame=frame)
    time = {"rate": rec.rate} if rec.timestamps is None else {"timestamps": rec.timestamps}
    return Case(rec.gyr, rec.acc, rec.mag, time, frame, truth=rec.quat)


def constant_rotation() -> Case:
    """Ideal signals of a constant body rate from a tilted start, 200 Hz."""
    rate, n, w = 200.0, 1200, np.array([0.3, -0.5, 1.0])
    q = [quat_from_zyx(0.4, -0.3, 0.2)]
    for _ in range(n - 1):
        q.append(qunit(qmul(q[-1], qexp(w / rate))))
    up, north = np.array([0.0, 0, 9.81]), np.array([0.0, 20.0, -40.0])
    acc = np.array([qrot(qconj(p), up) for p in q])
    mag = np.array([qrot(qconj(p), north) for p in q])
    return Case(np.tile(w, (n, 1)), acc, mag, {"rate": rate}, truth=np.array(q))


def rest_with_bias() -> Case:
    """8 s at rest, tilted, with a gyroscope bias and white noise: rest is detected after 1.5 s."""
    n, rng = 800, np.random.default_rng(11)
    q = quat_from_zyx(1.0, 0.2, -0.1)
    gyr = np.array([0.01, -0.02, 0.015]) + rng.normal(0, 0.002, (n, 3))
    acc = qrot(qconj(q), [0.0, 0, 9.81]) + rng.normal(0, 0.02, (n, 3))
    mag = qrot(qconj(q), [0.0, 20, -40]) + rng.normal(0, 0.3, (n, 3))
    return Case(gyr, acc, mag, {"rate": 100.0})


def missing_rows() -> Case:
    """NaN rows in each input on its own (the first accelerometer rows too, so the start is
    late), zero rows, and dropped samples (all three NaN)."""
    c = simulated(3, drop_probability=0.01)
    c.acc[:3] = np.nan
    c.gyr[100:106] = np.nan
    c.acc[300:340] = np.nan
    c.mag[500:580] = np.nan
    c.acc[700] = 0.0
    c.mag[710] = 0.0
    return c


def jittered_with_gap() -> Case:
    """Jittered timestamps, and 0.3 s of samples removed (a gap of 31 periods)."""
    c = simulated(4, jitter=0.002)
    keep = np.r_[0:600, 630 : len(c.gyr)]
    t = np.asarray(c.time["timestamps"])[keep]
    return Case(c.gyr[keep], c.acc[keep], c.mag[keep], {"timestamps": t})


def per_sample_dt() -> Case:
    c = simulated(5)
    dt = np.random.default_rng(5).uniform(0.005, 0.015, len(c.gyr))
    return Case(c.gyr, c.acc, c.mag, {"dt": dt})


def with_q0() -> Case:
    """Given the first orientation, output in NWU (simulated in ENU: the sensor readings of a
    z-up frame are the same, only the orientation's frame changes)."""
    c = simulated(6)
    assert c.truth is not None
    c.frame, c.q0 = "NWU", to_frame(c.truth[:1], "NWU")[0]
    return c


def magnet_nearby() -> Case:
    """A magnet near the sensor from 3 s to 5 s (the field's norm and dip change)."""
    return simulated(7, disturbances=[sim.Disturbance(3.0, 5.0, [15.0, -10.0, 20.0])])


CASES: dict[str, Callable[[], Case]] = {
    "simulated": lambda: simulated(1),
    "simulated-NED": lambda: simulated(2, frame="NED"),
    "constant-rotation": constant_rotation,
    "rest-with-bias": rest_with_bias,
    "missing-rows": missing_rows,
    "jittered-timestamps-gap": jittered_with_gap,
    "per-sample-dt": per_sample_dt,
    "q0-NWU": with_q0,
    "magnet-nearby": magnet_nearby,
}
_cache: dict[str, Case] = {}


def case(name: str) -> Case:
    if name not in _cache:
        _cache[name] = CASES[name]()
    return _cache[name]


Reference = Callable[..., tuple[np.ndarray, np.ndarray]]


def compare(
    make: Callable[[str], filters._Filter], ref: Reference, name: str, dims: int, **settings: Any
) -> tuple[float, float]:
    """Runs the filter (in the case's frame) and its reference (ENU, converted) on one case:
    the largest sign-invariant quaternion difference and the largest bias difference."""
    c = case(name)
    mag = c.mag if dims == 9 else None
    res = make(c.frame).run(c.gyr, c.acc, mag, q0=c.q0, **c.time)
    q0 = None if c.q0 is None else from_frame(c.q0, c.frame)
    q, b = ref(c.gyr, c.acc, mag, spacing(len(c.gyr), c.time), q0, **settings)
    np.testing.assert_allclose(np.linalg.norm(res.quat, axis=1), 1.0, atol=1e-12)
    return float(qdist(res.quat, to_frame(q, c.frame)).max()), float(np.abs(res.bias - b).max())


def outputs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Room for ``n`` orientations and bias estimates."""
    return np.empty((n, 4)), np.zeros((n, 3))


# ----- GyroIntegrator: strapdown integration ---------------------------------------------------
def ref_gyro(gyr, acc, mag, dt, q0):
    """``q_k = q_{k−1} ⊗ exp(ω_k·dt_k)``: the exact exponential of each step's rotation vector
    (rotation rate constant over the step, seed §II.2)."""
    out, bias = outputs(len(gyr))
    q, start = (IDENTITY, False) if q0 is None else (q0, True)
    for k in range(len(gyr)):
        m = mag[k] if mag is not None else None
        first = None if start else first_orientation(acc[k], m)
        if k == 0 and start:
            pass  # q0 is the orientation at the first sample: nothing to integrate
        elif first is not None:
            q, start = first[0], True  # the first sample defines the orientation at its time
        elif finite(gyr[k]):
            # Before the first usable accelerometer sample the integration runs from the identity.
            q = qunit(qmul(q, qexp(gyr[k] * dt[k])))
        out[k] = q
    return out, bias


# ----- Madgwick: gradient descent (ICORR 2011; 2010 report §3) -------------------------------
def madgwick_objective(q: np.ndarray, d: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's objective ``f(q, d, s) = q* ⊗ d ⊗ q − s`` and its Jacobian ``J`` written out
    for an earth-frame reference ``d = (0, d_y, d_z)`` (ENU: gravity ``(0, 0, 1)``, field
    ``(0, b_y, b_z)``; the paper's ``(b_x, 0, b_z)`` with north on x becomes north on y), in the
    paper's expanded form with the diagonal entries ``2(½ − q_i² − q_j²)``. With ``d = ẑ`` these
    are the paper's ``f_g`` and ``J_g``; ``q1..q4 = w, x, y, z``."""
    q1, q2, q3, q4 = q
    _, dy, dz = d
    f = np.array(
        [
            2 * dy * (q2 * q3 + q1 * q4) + 2 * dz * (q2 * q4 - q1 * q3) - s[0],
            2 * dy * (0.5 - q2 * q2 - q4 * q4) + 2 * dz * (q1 * q2 + q3 * q4) - s[1],
            2 * dy * (q3 * q4 - q1 * q2) + 2 * dz * (0.5 - q2 * q2 - q3 * q3) - s[2],
        ]
    )
    jac = np.array(
        [
            [
                2 * dy * q4 - 2 * dz * q3,
                2 * dy * q3 + 2 * dz * q4,
                2 * dy * q2 - 2 * dz * q1,
                2 * dy * q1 + 2 * dz * q2,
            ],
            [2 * dz * q2, -4 * dy * q2 + 2 * dz * q1, 2 * dz * q4, -4 * dy * q4 + 2 * dz * q3],
            [-2 * dy * q2, -2 * dy * q1 - 4 * dz * q2, 2 * dy * q4 - 4 * dz * q3, 2 * dy * q3],
        ]
    )
    return f, jac


def ref_madgwick(gyr, acc, mag, dt, q0, beta=0.1):
    """``q̇ = ½ q ⊗ (0, ω) − β ∇f/|∇f|``, ``∇f = Jᵀf`` over the stacked gravity and field
    objectives, ``q_t = q_{t−1} + q̇ Δt`` normalised; the field reference ``h = q ⊗ m̂ ⊗ q*``,
    ``b = (0, |h_xy|, h_z)`` (deviation: north on y in ENU instead of the paper's x).
    ``J`` is the paper's Jacobian of its ``f`` (whose diagonal terms use ``|q| = 1``)."""
    out, bias = outputs(len(gyr))
    q, start = (IDENTITY, False) if q0 is None else (q0, True)
    for k in range(len(gyr)):
        m = mag[k] if mag is not None and usable(mag[k]) else None
        first = None if start else first_orientation(acc[k], m)
        if k == 0 and start:
            pass  # q0 is the orientation at the first sample
        elif first is not None:
            q, start = first[0], True
        elif not finite(gyr[k]):
            pass  # hold
        else:
            # Deviation (documented in madgwick.rs): the gyroscope step first, normalised, and
            # the gradient evaluated at that prediction rather than at q_{t−1} (one sample of lag).
            q = qunit(q + 0.5 * qmul(q, np.r_[0.0, gyr[k]]) * dt[k])
            if usable(acc[k]):
                terms = [(EZ, acc[k] / np.linalg.norm(acc[k]))]
                if m is not None:
                    mh = m / np.linalg.norm(m)
                    h = qrot(q, mh)
                    terms.append((np.array([0.0, np.hypot(h[0], h[1]), h[2]]), mh))
                grad = np.zeros(4)
                for d, s in terms:
                    f, jac = madgwick_objective(q, d, s)
                    grad += jac.T @ f
                if np.linalg.norm(grad) > 0:
                    q = qunit(q - beta * grad / np.linalg.norm(grad) * dt[k])
        out[k] = q
    return out, bias


# ----- Mahony: explicit complementary filter with bias (IEEE TAC 2008) ----------------------
def ref_mahony(gyr, acc, mag, dt, q0, kp=0.3, ki=0.001):
    """``Ṙ̂ = R̂ (Ω_y − b̂ + k_P ω_mes)×``, ``b̂̇ = −k_I ω_mes``, ``ω_mes = Σ k_i v_i × v̂_i``
    with ``v̂_i = R̂ᵀ v_0i`` and unit weights: gravity (up, ``v_0 = ẑ``, measured ``â``) and the
    field (``v_0 = b = (0, |h_xy|, h_z)``, ``h = q ⊗ m̂ ⊗ q*``, measured ``m̂``; deviation as in
    Madgwick's filter: the reference from the measurement itself, north on y).

    Deviations (documented in mahony.rs): the flow is split into a prediction
    ``q⁻ = q ⊗ exp((ω − b̂) Δt)`` and a correction ``q = q⁻ ⊗ exp(k_P ω_mes Δt)`` with ω_mes
    evaluated at q⁻ (exponential maps, not first-order steps); ``|h_xy|`` is the previous
    update's (the current one at the first field reading)."""
    out, bias = outputs(len(gyr))
    q, start = (IDENTITY, False) if q0 is None else (q0, True)
    b, h_prev = np.zeros(3), 0.0
    for k in range(len(gyr)):
        m = mag[k] if mag is not None and usable(mag[k]) else None
        first = None if start else first_orientation(acc[k], m)
        if k == 0 and start:
            pass  # q0 is the orientation at the first sample
        elif first is not None:
            q, start = first[0], True
        elif not finite(gyr[k]):
            pass  # hold
        else:
            q = qunit(qmul(q, qexp((gyr[k] - b) * dt[k])))
            if usable(acc[k]):
                v_hat = qrot(qconj(q), EZ)
                w_mes = np.cross(acc[k] / np.linalg.norm(acc[k]), v_hat)
                if m is not None:
                    mh = m / np.linalg.norm(m)
                    h = qrot(q, mh)
                    h_xy = h_prev if h_prev > 0 else np.hypot(h[0], h[1])
                    h_prev = np.hypot(h[0], h[1])
                    w_mes += np.cross(mh, qrot(qconj(q), [0.0, h_xy, h[2]]))
                b = b - ki * w_mes * dt[k]
                q = qmul(q, qexp(kp * w_mes * dt[k]))
        out[k], bias[k] = q, b
    return out, bias


# ----- EulerComplementaryFilter: the seed's eq. 15 on roll, pitch, yaw ------------------------
def zyx_angles(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of ``q = Rz(yaw)·Ry(pitch)·Rx(roll)``."""
    w, x, y, z = q
    return np.array(
        [
            np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0)),
            np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
        ]
    )


def ref_euler(gyr, acc, mag, dt, q0, tau=1 / (2 * np.pi * 0.05)):
    """Seed eq. 15 per angle, ``angle = (1 − α)(angle + ω dt) + α angle_acc``, ``α = dt/(τ + dt)``,
    with ω the ZYX Euler-angle rates of the body rates; roll and pitch from the accelerometer
    (eqs. 12–13), yaw from the tilt-compensated magnetometer (eq. 14; gyroscope only in 6D).

    Deviations (documented in euler.rs and orientation.rs): eqs. 12–13 in the atan2 form of the
    ZYX angles, ``φ = atan2(A_y, A_z)``, ``θ = atan2(−A_x, √(A_y² + A_z²))`` (the printed
    ``tan⁻¹(A_y/√(A_x² + A_z²))`` is not the ZYX roll, and ENU's pitch has the opposite sign);
    eq. 14 as the standard tilt compensation (the printed one has sign and term errors and no
    arctangent), ``ψ = atan2(X_h, Y_h)`` for ENU's yaw from east; the blend taken on the circle
    (``pred + α·wrap(meas − pred)``); the angles brought back into range through the quaternion
    after each step; ``cos θ`` kept ≥ 1e-6 in magnitude."""
    out, bias = outputs(len(gyr))
    ang, start = (np.zeros(3), False) if q0 is None else (zyx_angles(q0), True)

    def measured(k: int) -> np.ndarray | None:
        a = acc[k]
        if not usable(a):
            return None
        roll, pitch = np.arctan2(a[1], a[2]), np.arctan2(-a[0], np.hypot(a[1], a[2]))
        yaw = ang[2]
        if mag is not None and usable(mag[k]):
            mx, my, mz = mag[k]
            xh = mx * np.cos(pitch) + my * np.sin(pitch) * np.sin(roll) + mz * np.sin(pitch) * np.cos(roll)
            yh = my * np.cos(roll) - mz * np.sin(roll)
            yaw = np.arctan2(xh, yh)
        return np.array([roll, pitch, yaw])

    for k in range(len(gyr)):
        meas = None if k == 0 and start else measured(k)
        if k == 0 and start:
            pass
        elif not start and meas is not None:
            ang, start = meas, True
        elif not finite(gyr[k]):
            pass
        else:
            r, p, _ = ang
            cp = np.cos(p) if abs(np.cos(p)) >= 1e-6 else np.copysign(1e-6, np.cos(p))
            wx, wy, wz = gyr[k]
            t = np.sin(r) * wy + np.cos(r) * wz
            pred = ang + np.array([wx + np.sin(p) / cp * t, np.cos(r) * wy - np.sin(r) * wz, t / cp]) * dt[k]
            alpha = dt[k] / (tau + dt[k])
            if meas is not None:
                with_yaw = mag is not None and usable(mag[k])
                for i in range(3 if with_yaw else 2):
                    pred[i] += alpha * wrap(meas[i] - pred[i])
            ang = zyx_angles(quat_from_zyx(wrap(pred[2]), pred[1], wrap(pred[0])))
        out[k] = quat_from_zyx(ang[2], ang[1], ang[0])
    return out, bias


# ----- ComplementaryFilter: eq. 15 on quaternions in VQF's structure --------------------------
class RestDetector:
    """VQF's rest detector (Laidig & Seel 2023): gyroscope and accelerometer within
    thresholds of their first-order low-pass values, and the low-pass rate a plausible bias,
    for a minimum time."""

    def __init__(self, th_gyr=2 * DEG, th_acc=0.5, bias_clip=2 * DEG, min_t=1.5, tau=0.5):
        self.th = (th_gyr, th_acc, bias_clip, min_t, tau)
        self.gyr_lp: np.ndarray | None = None
        self.acc_lp = np.zeros(3)
        self.t = 0.0

    def update(self, gyr: np.ndarray, acc: np.ndarray, dt: float) -> bool:
        th_gyr, th_acc, clip, min_t, tau = self.th
        if self.gyr_lp is None:
            self.gyr_lp, self.acc_lp = gyr.copy(), acc.copy()
        k = gain(dt, tau)
        self.gyr_lp = self.gyr_lp + k * (gyr - self.gyr_lp)
        self.acc_lp = self.acc_lp + k * (acc - self.acc_lp)
        still = (
            np.linalg.norm(gyr - self.gyr_lp) <= th_gyr
            and np.linalg.norm(acc - self.acc_lp) <= th_acc
            and np.abs(self.gyr_lp).max() <= clip
        )
        self.t = self.t + dt if still else 0.0
        return self.t >= min_t


def ref_complementary(
    gyr,
    acc,
    mag,
    dt,
    q0,
    tau_acc=3.0,
    tau_mag=9.0,
    rest=False,
    tau_bias_rest=2.0,
    bias_clip=2 * DEG,
    acc_gate=np.inf,
):
    """Seed eq. 15 as VQF (Laidig & Seel 2023) does it on quaternions: ``q = Rz(δ) ⊗ q_acc ⊗
    q_gyr``. ``q_gyr`` integrates ω − b̂ exactly; the specific force rotated into that
    almost-inertial frame passes two first-order low-pass stages of ``tau_acc/2`` (VQF's
    second-order filter, mean delay tau_acc) and ``q_acc`` is the smallest rotation making it
    vertical; the field's horizontal direction in the frame of ``q_acc ⊗ q_gyr`` is low-pass
    filtered as a unit 2D vector with ``tau_mag`` and ``δ`` turns it north. ``rest=True`` adds
    the rest-phase bias: ``b̂`` low-pass filters the rest detector's low-pass gyroscope
    (``tau_bias_rest``, clipped to ``bias_clip``) while at rest, as VQF's rest-phase estimate.
    ``acc_gate`` skips the accelerometer where ``| |a| − 9.81 |`` exceeds it.

    Deviations (documented in complementary.rs): the heading is a low-pass filter of the
    field's direction vector, not of the angle (the same to first order); the first readings
    are averaged (gain ``max(k, 1/n)``, starting at ½ after a TRIAD start and at 1 after a tilt-only
    start); the first sample initialises by TRIAD with the filter state consistent with it
    (``q0`` instead: a vertical filtered force, no heading correction, no averaging)."""
    out, bias = outputs(len(gyr))
    b, det = np.zeros(3), RestDetector()
    v = np.array([0.0, 1.0])  # the filtered horizontal field direction, north at the start
    if q0 is not None:
        q_gyr, lp1, lp, k_avg, start = q0, np.array([0.0, 0, 9.81]), np.array([0.0, 0, 9.81]), 0.0, True
    else:
        q_gyr, lp1, lp, k_avg, start = IDENTITY, None, None, 0.0, False
    for k in range(len(gyr)):
        ka, km = gain(dt[k], tau_acc / 2), gain(dt[k], tau_mag)
        m = mag[k] if mag is not None and finite(mag[k]) else None
        if k == 0 and start:
            pass
        elif not start:
            first = first_orientation(acc[k], m)
            if first is None:
                out[k] = IDENTITY  # nothing to start from yet
                continue
            (q_gyr, with_mag), start = first, True
            lp1 = lp = qrot(q_gyr, acc[k])
            k_avg = 0.5 if with_mag else 1.0
        elif finite(gyr[k]):
            if finite(acc[k]) and rest and det.update(gyr[k], acc[k], dt[k]):
                b = np.clip(b + gain(dt[k], tau_bias_rest) * (det.gyr_lp - b), -bias_clip, bias_clip)
            q_gyr = qunit(qmul(q_gyr, qexp((gyr[k] - b) * dt[k])))
            if usable(acc[k]) and abs(np.linalg.norm(acc[k]) - 9.81) <= acc_gate:
                lp1 = lp1 + ka * (qrot(q_gyr, acc[k]) - lp1)
                lp = lp + ka * (lp1 - lp)
            if m is not None:
                h = qrot(qmul(tilt_quat(lp), q_gyr), m)[:2]
                if np.linalg.norm(h) > 0:
                    kk = max(km, k_avg)
                    if k_avg > 0:
                        k_avg = k_avg / (k_avg + 1)
                        k_avg = 0.0 if k_avg < km else k_avg
                    v = v + kk * (h / np.linalg.norm(h) - v)
        delta = np.arctan2(v[0], v[1])
        out[k] = qmul([np.cos(delta / 2), 0, 0, np.sin(delta / 2)], qmul(tilt_quat(lp), q_gyr))
        bias[k] = b
    return out, bias


# ----- KalmanFilter: multiplicative EKF with gyroscope bias (Markley 2003) -------------------
def joseph(p: np.ndarray, k: np.ndarray, h: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``(I − KH) P (I − KH)ᵀ + K R Kᵀ``: the covariance after an update with any gain ``K``."""
    a = np.eye(len(p)) - k @ h
    return a @ p @ a.T + k @ r @ k.T


def field_close(a: np.ndarray, b: np.ndarray, norm_th: float, dip_th: float) -> bool:
    """Field ``a`` (horizontal, vertical) within the relative norm ``norm_th`` and the dip
    ``dip_th`` (rad) of field ``b``."""
    ratio = np.linalg.norm(a) / np.linalg.norm(b)
    angle = np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1))
    return bool(1 - norm_th < ratio < 1 + norm_th and angle < dip_th)


def ref_kalman(
    gyr,
    acc,
    mag,
    dt,
    q0,
    gyr_noise=0.002,
    gyr_rate_noise=0.006,
    bias_noise=2e-5,
    acc_noise=0.01,
    acc_lin_factor=0.3,
    acc_inflation_max=100.0,
    tau_acc=1.5,
    mag_noise=0.1,
    tau_mag=10.0,
    acc_bias=0.02,
    bias_init=0.01,
    gravity=9.81,
    bias_clip=2 * DEG,
    mag_norm_th=0.1,
    mag_dip_th=10 * DEG,
    mag_ref_tau=20.0,
    rest=True,
    rest_gyr_noise=0.001,
    acc_gate=np.inf,
    mag_gate=3.0,
    tau_mag_gate=1.0,
    sigma_out=None,
):
    """The model documented in kalman.rs (Markley 2003; Solà 2017 §7; Sabatini 2006/2011;
    Laidig & Seel 2023). Nominal ``q`` (sensor → ENU), ``b``; error state ``x = [δθ, δb]`` with
    ``q_true = exp(δθ) ⊗ q`` (δθ in ENU) and ``b_true = b + δb``.

    * prediction: ``q ← q ⊗ exp((ω − b) dt)``, ``Φ = [[I, −R dt], [0, I]]`` (R of the new q),
      ``P ← Φ P Φᵀ + diag((σ_g² + (k_ω |ω − b|)²) dt I, σ_b² dt I)``;
    * updates, in this order, each linearised about the prediction with its residual corrected
      to first order by the corrections ``dx`` before it, gains ``K = Π P Hᵀ S⁻¹`` (``Π`` a
      projection), covariance in Joseph form; ``dx`` applied once, ``q ← exp(δθ) ⊗ q``,
      ``b ← clip(b + δb)``, and the filtered specific force turned with it, ``a ← a + δθ × a``:
      - at rest, zero rate: ``z = ω − b``, ``H = [0, I]``, ``R = σ_r²/dt I``; gravity
        ``g ← g + k_rest (|a| − g)``;
      - accelerometer (unless ``| |a| − g |`` exceeds ``acc_gate``): ``R a`` low-pass filtered
        by two stages of ``tau_acc/2``; the level ``ℓ`` of ``|R a − a_lp|²/g²`` by one; the
        direction ``â + dθ × â ≈ ẑ + ẑ × δθ`` of ``a_lp``, ``z = (a_y, −a_x)``,
        ``H = [I₂, 0]``, ``R = min(σ_a² + c² ℓ, σ_a² m) · max(τ, dt)/dt · I₂``,
        ``Π = I − diag(ẑẑᵀ, v vᵀ)``, ``v = Rᵀẑ`` (neither the heading nor the bias about the
        vertical);
      - magnetometer heading: the field ``R m + dθ × R m``, rejected unless its (horizontal,
        vertical) parts are within the learned reference's norm and dip thresholds (reference
        low-pass ``mag_ref_tau``), ``z = atan2(m_x, m_y)``, ``H = [−m_z m_x/h², −m_z m_y/h², 1,
        0, 0, 0]`` (the tilt error's tan(dip) share), ``R = (σ_m² + |H_tilt|² σ_ab²)
        max(τ_m, dt)/dt`` (``σ_ab`` the unobservable accelerometer bias's tilt),
        ``Π = diag(0, 0, 1, 1, 1, 1)`` (never the tilt); and rejected while the residual of the
        field's horizontal direction low-pass filtered with ``tau_mag_gate`` (every reading,
        before the norm/dip test) exceeds ``mag_gate · √(H P Hᵀ + σ_m²)`` (the innovation gate).
    Start: TRIAD, ``P = diag(0.05², 0.05², 0.5², σ_b0² I)`` (without the field, variance 1
    about the sensor's z axis), ``a_lp = R a``; ``q0``: ``P = diag(0.01² I, σ_b0² I)``,
    ``a_lp = g ẑ``. ``sigma_out``, a list, receives each sample's ``(√(P₀₀ + P₁₁ + 2σ_ab²),
    √P₂₂)``."""
    n, eye3, z3 = len(gyr), np.eye(3), np.zeros((3, 3))
    out, bias = outputs(n)
    q, b = (IDENTITY, np.zeros(3)) if q0 is None else (q0, np.zeros(3))
    p = (
        np.diag([0.05**2] * 3 + [bias_init**2] * 3)
        if q0 is None
        else np.diag([0.01**2] * 3 + [bias_init**2] * 3)
    )
    g, lin = gravity, 0.0
    lp1 = lp = np.array([0.0, 0.0, gravity])
    start, det, ref = q0 is not None, RestDetector(bias_clip=bias_clip), None
    gate_dir = np.array([0.0, 1.0])
    for k in range(n):
        h = dt[k]
        m = mag[k] if mag is not None and usable(mag[k]) else None
        first = None if start else first_orientation(acc[k], m)
        if k == 0 and start:
            pass
        elif first is not None:
            (q, with_mag), start = first, True
            p = np.diag([0.05**2] * 2 + [0.5**2] + [bias_init**2] * 3)
            if not with_mag:
                zs = qrot(q, EZ)
                p[:3, :3] = 0.05**2 * eye3 + (1 - 0.05**2) * np.outer(zs, zs)
            lp1 = lp = qrot(q, acc[k])
            if m is not None:
                mg = qrot(q, m)
                ref = np.array([np.hypot(mg[0], mg[1]), mg[2]])
            gate_dir = np.array([0.0, 1.0])
        elif not finite(gyr[k]):
            pass  # hold (nor is the covariance propagated)
        else:
            w = gyr[k] - b
            q = qunit(qmul(q, qexp(w * h)))
            rot = qmatrix(q)
            phi = np.block([[eye3, -rot * h], [z3, eye3]])
            qg = (gyr_noise**2 + gyr_rate_noise**2 * (w @ w)) * h
            p = phi @ p @ phi.T + np.diag([qg] * 3 + [bias_noise**2 * h] * 3)
            dx, used = np.zeros(6), False
            if finite(acc[k]) and rest and det.update(gyr[k], acc[k], h):
                g = g + gain(h, 0.5) * (np.linalg.norm(acc[k]) - g)
                hm = np.hstack([z3, eye3])
                rm = rest_gyr_noise**2 / h * eye3
                kg = p @ hm.T @ np.linalg.inv(hm @ p @ hm.T + rm)
                dx, p, used = kg @ (gyr[k] - b), joseph(p, kg, hm, rm), True
            if usable(acc[k]) and abs(np.linalg.norm(acc[k]) - g) <= acc_gate:
                ag, kl = rot @ acc[k], gain(h, tau_acc / 2)
                lp1 = lp1 + kl * (ag - lp1)
                lp = lp + kl * (lp1 - lp)
                lin = lin + kl * (np.sum((ag - lp) ** 2) / g**2 - lin)
                a = lp / np.linalg.norm(lp)
                a = a + np.cross(dx[:3], a)
                hm = np.hstack([np.eye(2), np.zeros((2, 4))])
                var = min(acc_noise**2 + acc_lin_factor**2 * lin, acc_noise**2 * acc_inflation_max)
                rm = var * max(tau_acc, h) / h * np.eye(2)
                v = rot.T @ EZ
                proj = np.eye(6) - np.block([[np.outer(EZ, EZ), z3], [z3, np.outer(v, v)]])
                kg = proj @ p @ hm.T @ np.linalg.inv(hm @ p @ hm.T + rm)
                dx, p, used = dx + kg @ [a[1], -a[0]], joseph(p, kg, hm, rm), True
            if m is not None:
                mg = rot @ m
                mg = mg + np.cross(dx[:3], mg)
                cur = np.array([np.hypot(mg[0], mg[1]), mg[2]])
                h2 = mg[0] ** 2 + mg[1] ** 2
                if h2 >= 1e-12 * (mg @ mg):
                    gate_dir = gate_dir + gain(h, tau_mag_gate) * (mg[:2] / np.sqrt(h2) - gate_dir)
                ref = cur if ref is None else ref
                if field_close(cur, ref, mag_norm_th, mag_dip_th) and h2 >= 1e-12 * (mg @ mg):
                    hm = np.array([[-mg[2] * mg[0] / h2, -mg[2] * mg[1] / h2, 1.0, 0, 0, 0]])
                    hph = (hm @ p @ hm.T)[0, 0]
                    psi_lp = np.arctan2(gate_dir[0], gate_dir[1])
                    if mag_gate is None or psi_lp**2 <= mag_gate**2 * (hph + mag_noise**2):
                        ref = ref + gain(h, mag_ref_tau) * (cur - ref)
                        ht = hm[0, :2] @ hm[0, :2]
                        rm = np.array([[(mag_noise**2 + ht * acc_bias**2) * max(tau_mag, h) / h]])
                        proj = np.diag([0.0, 0, 1, 1, 1, 1])
                        kg = proj @ p @ hm.T / (hm @ p @ hm.T + rm)
                        dx = dx + kg[:, 0] * np.arctan2(mg[0], mg[1])
                        p, used = joseph(p, kg, hm, rm), True
            if used:
                q = qunit(qmul(qexp(dx[:3]), q))
                b = np.clip(b + dx[3:], -bias_clip, bias_clip)
                lp1, lp = lp1 + np.cross(dx[:3], lp1), lp + np.cross(dx[:3], lp)
        out[k], bias[k] = q, b
        if sigma_out is not None:
            sigma_out.append((np.sqrt(p[0, 0] + p[1, 1] + 2 * acc_bias**2), np.sqrt(p[2, 2])))
    return out, bias


# ----- the tests -------------------------------------------------------------------------------
NAMES = list(CASES)
DIMS = [6, 9]


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_gyro_integrator_matches_reference(name: str, dims: int) -> None:
    dq, _ = compare(lambda f: filters.GyroIntegrator(frame=f), ref_gyro, name, dims)
    assert dq < TOL


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_madgwick_matches_reference(name: str, dims: int) -> None:
    # Regression: the gradient was the homogeneous form's, 2q(d·f) more than the paper's Jᵀf,
    # which made the normalised step up to 1.45× the paper's for the same β.
    dq, _ = compare(lambda f: filters.Madgwick(beta=0.05, frame=f), ref_madgwick, name, dims, beta=0.05)
    assert dq < TOL


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_mahony_matches_reference(name: str, dims: int) -> None:
    dq, db = compare(
        lambda f: filters.Mahony(kp=0.5, ki=0.05, frame=f), ref_mahony, name, dims, kp=0.5, ki=0.05
    )
    assert dq < TOL and db < TOL


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_euler_complementary_matches_reference(name: str, dims: int) -> None:
    dq, _ = compare(
        lambda f: filters.EulerComplementaryFilter(tau=1.5, frame=f), ref_euler, name, dims, tau=1.5
    )
    assert dq < TOL


PLAIN = {"rest_detection": False, "bias_estimation": False, "mag_rejection": False}


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_complementary_matches_reference(name: str, dims: int) -> None:
    make = lambda f: filters.ComplementaryFilter(tau_acc=2.0, tau_mag=5.0, frame=f, **PLAIN)  # noqa: E731
    dq, db = compare(make, ref_complementary, name, dims, tau_acc=2.0, tau_mag=5.0)
    assert dq < TOL and db == 0


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", ["rest-with-bias", "missing-rows", "per-sample-dt"])
def test_complementary_rest_bias_matches_reference(name: str, dims: int) -> None:
    make = lambda f: filters.ComplementaryFilter(tau_acc=2.0, tau_mag=5.0, frame=f, mag_rejection=False)  # noqa: E731
    dq, db = compare(make, ref_complementary, name, dims, tau_acc=2.0, tau_mag=5.0, rest=True)
    assert dq < TOL and db < TOL


@pytest.mark.parametrize("dims", DIMS)
def test_complementary_acc_gate_matches_reference(dims: int) -> None:
    make = lambda f: filters.ComplementaryFilter(frame=f, acc_gate=1.0, **PLAIN)  # noqa: E731
    dq, _ = compare(make, ref_complementary, "simulated", dims, acc_gate=1.0)
    assert dq < TOL


# The Kalman filter's references are kept apart from the others: its model may be redesigned.
@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_kalman_matches_reference(name: str, dims: int) -> None:
    dq, db = compare(lambda f: filters.KalmanFilter(frame=f), ref_kalman, name, dims)
    assert dq < TOL and db < TOL


@pytest.mark.parametrize("dims", DIMS)
@pytest.mark.parametrize("name", ["simulated", "missing-rows", "magnet-nearby"])
def test_kalman_sigma_matches_reference(name: str, dims: int) -> None:
    # The reported tilt and heading standard deviations are the reference's covariance.
    c = case(name)
    mag = c.mag if dims == 9 else None
    res = filters.KalmanFilter(frame=c.frame).run(c.gyr, c.acc, mag, q0=c.q0, **c.time)
    q0 = None if c.q0 is None else from_frame(c.q0, c.frame)
    sig: list[tuple[float, float]] = []
    ref_kalman(c.gyr, c.acc, mag, spacing(len(c.gyr), c.time), q0, sigma_out=sig)
    assert res.sigma is not None
    np.testing.assert_allclose(res.sigma, np.array(sig), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize(
    ("settings", "ref_settings", "name"),
    [
        ({"rest_detection": False}, {"rest": False}, "rest-with-bias"),
        ({"acc_gate": 1.0}, {"acc_gate": 1.0}, "simulated"),
        (
            {"gyr_noise": 0.01, "acc_noise": 0.02, "mag_noise": 0.3, "bias_noise": 1e-4, "tau_mag_ref": 2.0},
            {"gyr_noise": 0.01, "acc_noise": 0.02, "mag_noise": 0.3, "bias_noise": 1e-4, "mag_ref_tau": 2.0},
            "magnet-nearby",
        ),
        (
            {"gyr_rate_noise": 0.05, "tau_acc": 0.0, "acc_lin_factor": 1.0, "acc_inflation_max": 3.0},
            {"gyr_rate_noise": 0.05, "tau_acc": 0.0, "acc_lin_factor": 1.0, "acc_inflation_max": 3.0},
            "magnet-nearby",
        ),
    ],
)
def test_kalman_settings_match_reference(settings: dict, ref_settings: dict, name: str) -> None:
    make = lambda f: filters.KalmanFilter(frame=f, **settings)  # noqa: E731
    dq, db = compare(make, ref_kalman, name, 9, **ref_settings)
    assert dq < TOL and db < TOL


@pytest.mark.parametrize("kind", ["kalman", "complementary"])
def test_field_thresholds_refuse_infinity_and_accept_a_wide_tolerance(kind: str) -> None:
    # Regression: infinite thresholds were accepted and rejected every reading (cos(inf) = NaN).
    cls = filters.KalmanFilter if kind == "kalman" else filters.ComplementaryFilter
    for name in ("mag_norm_th", "mag_dip_th"):
        with pytest.raises(ImuflowError, match=f"`{name}` must be 0 or a number from 1e-12 to 1e12"):
            cls(**{name: np.inf})
    # No practical limit on the norm and the dip: in an undisturbed recording no reading is
    # rejected, and the Kalman filter matches its reference.
    c, th = case("simulated"), {"mag_norm_th": 1e6, "mag_dip_th": np.pi}
    if kind == "kalman":
        dq, _ = compare(lambda f: filters.KalmanFilter(frame=f, **th), ref_kalman, "simulated", 9, **th)
        assert dq < TOL
    res = cls(**th).run(c.gyr, c.acc, c.mag, **c.time)
    assert not res.mag_rejected[1:].any()
