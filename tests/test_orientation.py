"""imuflow.orientation against NumPy references built from known orientations (seed eqs. 12–14)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from imuflow import orientation as ori
from imuflow import rotation as rot
from imuflow.errors import ShapeError, ZeroNormError

G = 9.81
# Up and the earth field (north + down components) in each frame.
UP = {"ENU": [0, 0, 1.0], "NED": [0, 0, -1.0], "NWU": [0, 0, 1.0]}
FIELD = {"ENU": [0, 20.0, -40.0], "NED": [20.0, 0, 40.0], "NWU": [20.0, 0, -40.0]}


def qangle(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Sign-invariant rotation angle between quaternions (rad)."""
    d = np.abs(np.sum(p * q, axis=-1))
    return 2 * np.arccos(np.clip(d, 0, 1))


def random_euler(n: int, seed: int, max_pitch: float = np.radians(89)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi, n)
    pitch = rng.uniform(-max_pitch, max_pitch, n)
    roll = rng.uniform(-np.pi, np.pi, n)
    return np.stack([yaw, pitch, roll], axis=1)


def sensor_readings(q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
    acc = rot.rotate(q, G * np.array(UP[frame]), inverse=True)
    mag = rot.rotate(q, np.array(FIELD[frame]), inverse=True)
    return acc, mag


@pytest.mark.parametrize("frame", ["ENU", "NED", "NWU"])
def test_tilt_heading_and_quaternion_recover_the_truth(frame: str) -> None:
    ypr = random_euler(500, 1)
    q = rot.from_euler("ZYX", ypr)
    acc, mag = sensor_readings(q, frame)
    rp = ori.tilt_from_accel(acc, frame)
    np.testing.assert_allclose(rp[:, 0], ypr[:, 2], atol=1e-12)
    np.testing.assert_allclose(rp[:, 1], ypr[:, 1], atol=1e-12)
    psi = ori.heading_from_mag(mag, rp[:, 0], rp[:, 1], frame)
    np.testing.assert_allclose(np.angle(np.exp(1j * (psi - ypr[:, 0]))), 0, atol=1e-11)
    assert qangle(ori.from_accel_mag(acc, mag, frame), q).max() < 1e-7


def test_heading_formula_against_numpy_reference() -> None:
    # Seed eq. 14 with the de-rotation Ry(θ)Rx(φ) written out, and the atan2 forms per frame.
    rng = np.random.default_rng(2)
    m = rng.normal(size=(200, 3))
    phi, th = rng.uniform(-1.5, 1.5, 200), rng.uniform(-1.5, 1.5, 200)
    xh = m[:, 0] * np.cos(th) + m[:, 1] * np.sin(th) * np.sin(phi) + m[:, 2] * np.sin(th) * np.cos(phi)
    yh = m[:, 1] * np.cos(phi) - m[:, 2] * np.sin(phi)
    np.testing.assert_allclose(ori.heading_from_mag(m, phi, th, "NED"), np.arctan2(-yh, xh), atol=1e-13)
    np.testing.assert_allclose(ori.heading_from_mag(m, phi, th, "NWU"), np.arctan2(-yh, xh), atol=1e-13)
    np.testing.assert_allclose(ori.heading_from_mag(m, phi, th, "ENU"), np.arctan2(xh, yh), atol=1e-13)


def test_printed_tan_form_equals_atan2_form_only_in_its_range() -> None:
    # Printed eq. 12: roll = tan⁻¹(A_y/√(A_x²+A_z²)) is the ZYX roll when pitch = 0, |roll| < 90°.
    roll = np.radians(np.linspace(-89, 89, 50))
    q = rot.from_euler("ZYX", np.stack([np.zeros(50), np.zeros(50), roll], axis=1))
    acc, _ = sensor_readings(q, "ENU")
    printed = ori.tilt_from_accel(acc, printed=True)
    np.testing.assert_allclose(printed[:, 0], roll, atol=1e-12)
    # Printed eq. 13: pitch = tan⁻¹(A_x/√(A_y²+A_z²)) is minus the ZYX pitch for |pitch| < 90°, any roll.
    ypr = random_euler(300, 3)
    q = rot.from_euler("ZYX", ypr)
    acc, _ = sensor_readings(q, "ENU")
    printed = ori.tilt_from_accel(acc, printed=True)
    np.testing.assert_allclose(printed[:, 1], -ypr[:, 1], atol=1e-12)
    # Outside that range the printed roll is not the Euler roll: roll 120°, pitch 0.
    q = rot.from_euler("ZYX", [0.0, 0.0, np.radians(120)])
    acc, _ = sensor_readings(q, "ENU")
    assert abs(ori.tilt_from_accel(acc, printed=True, degrees=True)[0] - 60) < 1e-9
    assert abs(ori.tilt_from_accel(acc, degrees=True)[0] - 120) < 1e-9


def test_from_accel_mag_has_no_singularity_at_pitch_90() -> None:
    for roll in (0.0, 0.7, -2.0):
        q = rot.from_euler("ZYX", [0.4, np.pi / 2, roll])
        acc, mag = sensor_readings(q, "ENU")
        assert qangle(ori.from_accel_mag(acc, mag), q) < 1e-7


def test_nan_rows_and_errors() -> None:
    acc = np.array([[0, 0, G], [np.nan, 0, 0]])
    out = ori.tilt_from_accel(acc)
    assert np.isfinite(out[0]).all() and np.isnan(out[1]).all()
    with pytest.raises(ZeroNormError, match="acc"):
        ori.tilt_from_accel([[0.0, 0.0, 0.0]])
    with pytest.raises(ShapeError, match="acc"):
        ori.tilt_from_accel(np.zeros((5, 4)))
    with pytest.raises(ValueError, match="frame"):
        ori.from_accel_mag([0, 0, G], [0, 1, 0], frame="XYZ")
    with pytest.raises(ValueError, match="mag"):
        ori.from_accel_mag([0, 0, G], [0, 0, 5.0])


@given(
    st.floats(-np.pi, np.pi),
    st.floats(-np.pi / 2, np.pi / 2),
    st.floats(-np.pi, np.pi),
    st.floats(0.1, 100.0),
    st.sampled_from(["ENU", "NED", "NWU"]),
)
def test_from_accel_mag_inverts_the_measurement_model(yaw, pitch, roll, scale, frame) -> None:
    q = rot.from_euler("ZYX", [yaw, pitch, roll])
    acc, mag = sensor_readings(q, frame)
    # Any units: only directions matter.
    assert qangle(ori.from_accel_mag(acc * scale, mag / scale, frame), q) < 1e-7
