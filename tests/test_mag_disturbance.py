"""The complementary filter's heading gate (issue 25) on simulated recordings: a field turned by a
nearby structure (norm and dip unchanged, so invisible to the norm/dip test) and a magnet that
stays long enough to be adopted as a new field must not turn the heading; the same recordings
without disturbance come out unchanged. ``benches/mag_disturbance.py`` has the multi-sensor
figures."""

from __future__ import annotations

import numpy as np
import pytest

from imuflow import filters, metrics, rotation, simulate
from imuflow.simulate import Disturbance, ImuErrors, MagneticField

FIELD = MagneticField(dip=np.radians(66.0))
B = np.array([0.0, FIELD.strength * np.cos(FIELD.dip), -FIELD.strength * np.sin(FIELD.dip)])


def recording(disturbance: np.ndarray | None, seed: int):
    motion = simulate.concatenate(
        simulate.stationary(10.0), simulate.random_motion(150.0, seed=seed, peak_rate=3.0, peak_acc=4.0)
    )
    err = ImuErrors()
    if disturbance is not None:
        err.disturbances = [Disturbance(start=60.0, stop=120.0, field=disturbance)]
    return simulate.simulate(motion, err, seed=seed + 50, field=FIELD)


def heading_rmse(settings: dict, rec) -> float:
    q = filters.ComplementaryFilter(**settings).run(rec.gyr, rec.acc, rec.mag, rate=rec.rate).quat
    late = np.arange(len(q)) >= 1000
    return metrics.rmse(metrics.heading_error(q, rec.quat, degrees=True), late)


TURNED = rotation.rotate(rotation.from_rotvec([0.0, 0.0, np.radians(60.0)]), B) - B
MAGNET = np.array([30.0, -20.0, 10.0])


@pytest.mark.parametrize(("name", "field"), [("turned", TURNED), ("magnet", MAGNET)])
@pytest.mark.parametrize("seed", [3, 4])
def test_a_disturbance_for_a_minute_does_not_turn_the_heading(
    name: str, field: np.ndarray, seed: int
) -> None:
    rec = recording(field, seed)
    gated, plain = heading_rmse({}, rec), heading_rmse({"mag_heading_gate": None}, rec)
    clean = heading_rmse({}, recording(None, seed))
    assert gated < clean + 2.0, (name, gated, clean)
    assert plain > 4.0 * gated, (name, plain, gated)


@pytest.mark.parametrize("seed", [5, 6])
def test_the_gate_changes_nothing_without_disturbance(seed: int) -> None:
    rec = recording(None, seed)
    gated = filters.ComplementaryFilter().run(rec.gyr, rec.acc, rec.mag, rate=rec.rate)
    plain = filters.ComplementaryFilter(mag_heading_gate=None).run(rec.gyr, rec.acc, rec.mag, rate=rec.rate)
    assert gated.mag_rejected.mean() < 0.01
    assert abs(heading_rmse({}, rec) - heading_rmse({"mag_heading_gate": None}, rec)) < 0.1
    assert np.isfinite(gated.quat).all() and np.isfinite(plain.quat).all()


def test_the_gate_reopens_after_a_long_disturbance() -> None:
    # A field turned 35° for good: the gate (20°) widens at 0.1°/s after a rest until the new
    # direction is used (≈ 150 s), so the heading is not held off a real field forever.
    turned = rotation.rotate(rotation.from_rotvec([0.0, 0.0, np.radians(35.0)]), B) - B
    motion = simulate.concatenate(
        simulate.stationary(10.0), simulate.random_motion(400.0, seed=8, peak_rate=3.0)
    )
    err = ImuErrors(disturbances=[Disturbance(start=40.0, stop=1e9, field=turned)])
    rec = simulate.simulate(motion, err, seed=9, field=FIELD)
    res = filters.ComplementaryFilter().run(rec.gyr, rec.acc, rec.mag, rate=rec.rate)
    n = len(res.quat)
    assert res.mag_rejected[int(0.2 * n) : int(0.3 * n)].mean() > 0.9
    assert res.mag_rejected[-int(0.25 * n) :].mean() < 0.1
