"""The seed's §IV.3 / Fig. 8 experiment, simulated: a sensor rotated about its y axis only at 100 Hz.

The sensor sits 0.3 m from the rotation axis (an arm), so under motion the accelerometer also
reads centripetal and tangential accelerations. Gyroscope: white noise and a constant bias;
accelerometer and magnetometer: white noise. Bounds are derived in the comments.
"""

from __future__ import annotations

import numpy as np

from imuflow import filters, orientation, rotation

RATE = 100.0
G = 9.81
FIELD = np.array([0.0, 20.0, -40.0])
BIAS = np.array([0.002, 0.01, -0.003])  # rad/s, y axis 0.57°/s
ARM = np.array([0.3, 0.0, 0.0])  # m, sensor position relative to the rotation axis


def fig8(seconds: float = 60.0, rest: float = 5.0, amp: float = np.radians(60), seed: int = 0):
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    w = 2 * np.pi * 0.2
    tm = np.clip(t - rest, 0, None)
    pitch = amp * np.sin(w * tm)
    rate = np.where(t > rest, amp * w * np.cos(w * tm), 0.0)
    q = rotation.from_euler("ZYX", np.stack([np.zeros(n), pitch, np.zeros(n)], axis=1))
    # Position of the sensor on the arm and its acceleration (central differences, O(dt²)).
    p = rotation.rotate(q, ARM)
    a_g = np.gradient(np.gradient(p, 1 / RATE, axis=0), 1 / RATE, axis=0)
    rng = np.random.default_rng(seed)
    gyr = np.stack([np.zeros(n), rate, np.zeros(n)], axis=1) + BIAS + rng.normal(0, 0.005, (n, 3))
    acc = rotation.rotate(q, a_g + np.array([0.0, 0.0, G]), inverse=True) + rng.normal(0, 0.1, (n, 3))
    mag = rotation.rotate(q, FIELD, inverse=True) + rng.normal(0, 0.5, (n, 3))
    return t, gyr, acc, mag, q, pitch


def pitch_of(quat: np.ndarray) -> np.ndarray:
    return rotation.to_euler(quat, "ZYX", suppress_warnings=True)[:, 1]


def test_fig8_complementary_tracks_gyro_drifts_accel_is_noisy() -> None:
    t, gyr, acc, mag, q, pitch = fig8()
    moving = t > 5.0
    deg = np.degrees

    def rms(x: np.ndarray) -> float:
        return float(deg(np.sqrt(np.mean(x[moving] ** 2))))

    acc_only = orientation.tilt_from_accel(acc)[:, 1]
    gyro = pitch_of(filters.GyroIntegrator().run(gyr, acc, mag, rate=RATE).quat)
    euler = pitch_of(filters.EulerComplementaryFilter().run(gyr, acc, mag, rate=RATE).quat)
    cf = filters.ComplementaryFilter().run(gyr, acc, mag, rate=RATE)
    cf_pitch = pitch_of(cf.quat)
    kf = filters.KalmanFilter().run(gyr, acc, mag, rate=RATE)

    # Gyroscope only: the y bias integrates to 0.01 rad/s · 60 s = 34° by the end.
    assert abs(deg(gyro[-1] - pitch[-1])) > 0.5 * deg(BIAS[1] * t[-1])
    # Quaternion complementary filter: the bias is learned in the 5 s rest (residual
    # ≲ 20 % · 0.01 rad/s, × tau_acc 3 s ≈ 0.3°) and linear acceleration ≲ 0.7 m/s² survives the
    # 3 s low-pass at 0.2 Hz as ≈ 1/(2π·0.2·3) · 0.7/9.81 rad ≈ 1°: bound 2°, total error.
    assert rms(cf_pitch - pitch) < 2.0
    assert deg(rotation.angle_between(cf.quat[moving], q[moving])).max() < 4.0
    assert np.abs(cf.bias[400:500] - BIAS).max() < 0.2 * np.abs(BIAS).max() + 0.002
    # Eq. 15 on Euler angles without bias estimation: steady error b·τ = 0.01 · 3.18 s = 1.8°
    # plus the same filtered acceleration: bound 3°, and worse than the quaternion filter.
    assert rms(euler - pitch) < 3.0
    # Kalman filter: bias in its state; under motion its accelerometer noise is inflated by
    # the arm's acceleration, so it leans on the gyroscope (τ ≈ 6 s at rest): same 2° bound.
    assert rms(pitch_of(kf.quat) - pitch) < 2.0
    assert np.abs(kf.bias[-1] - BIAS).max() < 0.002
    # Accelerometer only: unbiased but noisy under motion — its error changes sample to sample
    # (noise 0.1/9.81 rad ≈ 0.6° per sample plus the arm's acceleration), the filters' do not.
    assert rms(acc_only - pitch) > 2 * rms(cf_pitch - pitch)
    jitter = lambda x: float(deg(np.std(np.diff(x[moving]))))  # noqa: E731
    assert jitter(acc_only - pitch) > 10 * jitter(cf_pitch - pitch)


def test_euler_filter_gimbal_lock_limit() -> None:
    # Seed Fig. 5: pitch up to 90° about y (9°/s for 10 s), then held still for 10 s.
    n = int(20 * RATE)
    t = np.arange(n) / RATE
    rng = np.random.default_rng(1)
    gyr_true = np.stack([0 * t, np.radians(9.0) * (t < 10), 0 * t], axis=1)
    q = np.empty((n, 4))
    q[0] = [1.0, 0, 0, 0]
    for i in range(1, n):
        q[i] = rotation.multiply(q[i - 1], rotation.from_rotvec(gyr_true[i] / RATE))
    q = rotation.normalize(q)
    acc = rotation.rotate(q, [0.0, 0.0, G], inverse=True) + rng.normal(0, 0.05, (n, 3))
    mag = rotation.rotate(q, FIELD, inverse=True) + rng.normal(0, 0.2, (n, 3))
    gyr = gyr_true + rng.normal(0, 0.002, (n, 3))
    cf = filters.ComplementaryFilter().run(gyr, acc, mag, rate=RATE)
    eu = filters.EulerComplementaryFilter().run(gyr, acc, mag, rate=RATE)
    hold = t > 10.5
    e_cf = np.degrees(rotation.angle_between(cf.quat, q))
    e_eu = np.degrees(rotation.angle_between(eu.quat, q))
    # Away from the lock both filters track (the Euler one adds no bias here).
    assert e_cf[t < 6].max() < 1.0 and e_eu[t < 6].max() < 1.0
    # At the lock roll and yaw are one degree of freedom: the Euler filter's roll wanders by
    # more than 10° while the sensor is still (the seed's Fig. 5), and its errors grow beyond
    # those of the quaternion filter, which does not depend on the representation.
    roll = eu.euler(degrees=True)[hold, 2]
    assert roll.max() - roll.min() > 10.0
    assert e_eu[hold].max() > 3 * e_cf[hold].max()
