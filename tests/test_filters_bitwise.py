"""The causal filters' outputs, bit for bit, as they were before the core took over the time base,
the typed settings and the named states (commit ab98817): SHA-256 prefixes of the quaternion,
bias and flag arrays of 64 runs (8 filter set-ups × 9D/6D × ENU/NED × rate/timestamps).

Only Madgwick's differ, by a deliberate fix (the paper's gradient, see
``test_filter_reference.py``), and the KalmanFilter's, redesigned in issue 12 (its hashes were
remade then). The heading gates of issue 25 are off in the pinned set-ups (the old outputs, bit
for bit, with the gate off); ``cf_gate`` and ``kalman_gate`` (the defaults) were pinned when
the gates were added. The inputs come from an integer generator, so they are the same
bits everywhere; the outputs go through the platform's ``exp``/``sin``/``cos``, so the hashes are
checked where they were made (x86-64 Linux) and skipped elsewhere.
"""

from __future__ import annotations

import hashlib
import platform
import sys

import numpy as np
import pytest

from imuflow import filters

pytestmark = pytest.mark.skipif(
    sys.platform != "linux" or platform.machine() != "x86_64",
    reason="the hashes were made on x86-64 Linux (libm rounding may differ elsewhere)",
)

HASHES = {
    "cf/ENU/6d/rate": "c68509080b1bd80a",
    "cf/ENU/6d/timestamps": "44efd2d178b6a6e1",
    "cf/ENU/9d/rate": "e1b636dac7207aee",
    "cf/ENU/9d/timestamps": "06062a176d4f0b33",
    "cf/NED/6d/rate": "6f679ed8c3953b2a",
    "cf/NED/6d/timestamps": "6fb1955c91cafd12",
    "cf/NED/9d/rate": "ae7889365d3a83c0",
    "cf/NED/9d/timestamps": "619fe2639766805d",
    "cf_motion/ENU/6d/rate": "bbda4924e8ba59ff",
    "cf_motion/ENU/6d/timestamps": "1a43fb8c8b817c35",
    "cf_motion/ENU/9d/rate": "76f07d03bfbe0cb1",
    "cf_motion/ENU/9d/timestamps": "698bb8cb3ab49712",
    "cf_motion/NED/6d/rate": "2c43f70f5917991e",
    "cf_motion/NED/6d/timestamps": "b18a423d117d54fc",
    "cf_motion/NED/9d/rate": "86e43d2d063c249b",
    "cf_motion/NED/9d/timestamps": "fbde33591e236627",
    "cf_norest/ENU/6d/rate": "5032193a61fc0902",
    "cf_norest/ENU/6d/timestamps": "253afbb920019a07",
    "cf_norest/ENU/9d/rate": "e3c9fd17c2730c86",
    "cf_norest/ENU/9d/timestamps": "e839ceb5e4496639",
    "cf_norest/NED/6d/rate": "6a83aaafe872b2c8",
    "cf_norest/NED/6d/timestamps": "9486f68f180d7d50",
    "cf_norest/NED/9d/rate": "2f06413aa142f3a8",
    "cf_norest/NED/9d/timestamps": "41539ee37f87b4af",
    "cf_gate/ENU/9d/rate": "79529f3f3f03ed27",
    "cf_gate/ENU/9d/timestamps": "e04fd1579de9393f",
    "cf_gate/ENU/6d/rate": "c68509080b1bd80a",
    "cf_gate/ENU/6d/timestamps": "44efd2d178b6a6e1",
    "cf_gate/NED/9d/rate": "cfc30dee2c2dbbd5",
    "cf_gate/NED/9d/timestamps": "7345725bd9a03b56",
    "cf_gate/NED/6d/rate": "6f679ed8c3953b2a",
    "cf_gate/NED/6d/timestamps": "6fb1955c91cafd12",
    "kalman_gate/ENU/9d/rate": "46b5ba496e10a722",
    "kalman_gate/ENU/9d/timestamps": "c597db76ff84d529",
    "kalman_gate/ENU/6d/rate": "87fd87c3c3143464",
    "kalman_gate/ENU/6d/timestamps": "e35a81f541976ded",
    "kalman_gate/NED/9d/rate": "ab08d23c9ecb5eba",
    "kalman_gate/NED/9d/timestamps": "dfe84fc988f193c4",
    "kalman_gate/NED/6d/rate": "7322542e42c57bea",
    "kalman_gate/NED/6d/timestamps": "1714739543b98d85",
    "euler/ENU/6d/rate": "6adf4831cc8c502d",
    "euler/ENU/6d/timestamps": "4ba0c60845cdb574",
    "euler/ENU/9d/rate": "20d78f0f706daafa",
    "euler/ENU/9d/timestamps": "58cec43f79ce943a",
    "euler/NED/6d/rate": "aa8c3f0b6e598777",
    "euler/NED/6d/timestamps": "4971bb58bcaaa110",
    "euler/NED/9d/rate": "05b1159ced9b322b",
    "euler/NED/9d/timestamps": "4ae626c93c71f052",
    "gyro/ENU/6d/rate": "09b1e8ec8c3f4509",
    "gyro/ENU/6d/timestamps": "029b1df13564d9db",
    "gyro/ENU/9d/rate": "2f16300783cf16b9",
    "gyro/ENU/9d/timestamps": "d7c6e6d8a722f5cc",
    "gyro/NED/6d/rate": "70b611217bdc1b48",
    "gyro/NED/6d/timestamps": "27ec47b4edfb1bf9",
    "gyro/NED/9d/rate": "3461f16c58fb0144",
    "gyro/NED/9d/timestamps": "62fddfa4e5494cfe",
    "kalman/ENU/6d/rate": "87fd87c3c3143464",
    "kalman/ENU/6d/timestamps": "e35a81f541976ded",
    "kalman/ENU/9d/rate": "479413ec78c3a861",
    "kalman/ENU/9d/timestamps": "33382d2296b1e2b7",
    "kalman/NED/6d/rate": "7322542e42c57bea",
    "kalman/NED/6d/timestamps": "1714739543b98d85",
    "kalman/NED/9d/rate": "2ba15f52df080a33",
    "kalman/NED/9d/timestamps": "4943b2d6b561899a",
    "madgwick/ENU/6d/rate": "fb7fb890e42d106a",  # the paper's gradient (was 2e4abfcb5b253d4f)
    "madgwick/ENU/6d/timestamps": "bfac7aed82329694",  # the paper's gradient (was d401ee5ea74a0005)
    "madgwick/ENU/9d/rate": "e4afeda940dd08e3",  # the paper's gradient (was a6eb329ef4bf32b1)
    "madgwick/ENU/9d/timestamps": "b46989ab6e4a2f31",  # the paper's gradient (was 9d7b1dc282d206a6)
    "madgwick/NED/6d/rate": "0f88f1d8540ce372",  # the paper's gradient (was 786bcf3a42e1d4cd)
    "madgwick/NED/6d/timestamps": "f750702c941676e6",  # the paper's gradient (was 5c27b3fba0d8a0c4)
    "madgwick/NED/9d/rate": "1d9892352a523b50",  # the paper's gradient (was b3ee5f065b19a757)
    "madgwick/NED/9d/timestamps": "9f9ce91cc38f676d",  # the paper's gradient (was cf7335adf532cf31)
    "mahony/ENU/6d/rate": "8e3b1060f13d372e",
    "mahony/ENU/6d/timestamps": "4713f29501bd31b9",
    "mahony/ENU/9d/rate": "f6ad12df8491d1dc",
    "mahony/ENU/9d/timestamps": "f576ecc73ae2850e",
    "mahony/NED/6d/rate": "06f13cfb154ffa6f",
    "mahony/NED/6d/timestamps": "130138f8b70e4139",
    "mahony/NED/9d/rate": "000ade8251504bc0",
    "mahony/NED/9d/timestamps": "ed90fadce96c5386",
}


def lcg(n: int, seed: int) -> np.ndarray:
    """``n`` numbers in [−0.5, 0.5) from a 64-bit linear congruential generator."""
    out = np.empty(n)
    s = seed
    for i in range(n):
        s = (s * 6364136223846793005 + 1442695040888963407) % 2**64
        out[i] = (s >> 11) / 2**53 - 0.5
    return out


def inputs(n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    u = lcg(9 * n, 12345).reshape(n, 9)
    gyr = np.cumsum(0.02 * u[:, :3], axis=0)
    gyr[1000:1400] = 0.003 + 0.0005 * u[1000:1400, :3]  # a rest phase with a bias
    acc = np.array([0.0, 0.0, 9.81]) + 0.3 * u[:, 3:6]
    mag = np.array([0.0, 20.0, -40.0]) + 0.5 * u[:, 6:9]
    gyr[500] = np.nan
    acc[700] = np.nan
    mag[900:905] = np.nan
    t = np.cumsum(0.01 + 0.002 * lcg(n, 99))
    return gyr, acc, mag, t


def digest(res: filters.FilterResult) -> str:
    h = hashlib.sha256()
    for a in (res.quat, res.bias, res.flags):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


MAKE = {
    "gyro": lambda fr: filters.GyroIntegrator(frame=fr),
    "cf": lambda fr: filters.ComplementaryFilter(frame=fr, mag_heading_gate=None),
    "cf_motion": lambda fr: filters.ComplementaryFilter(
        frame=fr, tau_bias_motion=30.0, mag_heading_gate=None
    ),
    "cf_norest": lambda fr: filters.ComplementaryFilter(
        frame=fr, rest_detection=False, mag_heading_gate=None
    ),
    "cf_gate": lambda fr: filters.ComplementaryFilter(frame=fr),
    "madgwick": lambda fr: filters.Madgwick(frame=fr, beta=0.05),
    "mahony": lambda fr: filters.Mahony(frame=fr, kp=0.5, ki=0.01),
    "euler": lambda fr: filters.EulerComplementaryFilter(frame=fr),
    "kalman": lambda fr: filters.KalmanFilter(frame=fr, mag_gate=None),
    "kalman_gate": lambda fr: filters.KalmanFilter(frame=fr),
}


@pytest.mark.parametrize("name", list(MAKE))
def test_outputs_are_bit_identical_to_before(name: str) -> None:
    gyr, acc, mag, t = inputs()
    for fr in ("ENU", "NED"):
        for dims, m in (("9d", mag), ("6d", None)):
            got = digest(MAKE[name](fr).run(gyr, acc, m, rate=100.0))
            assert got == HASHES[f"{name}/{fr}/{dims}/rate"], (fr, dims, "rate")
            got = digest(MAKE[name](fr).run(gyr, acc, m, timestamps=t))
            assert got == HASHES[f"{name}/{fr}/{dims}/timestamps"], (fr, dims, "timestamps")
