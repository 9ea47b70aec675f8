"""Position: the gyroscope-versus-accelerometer timing offset (``track(time_offset=...)``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from imuflow import errors, position
from imuflow import simulate as sim

RATE = 200.0


def _late(g: np.ndarray, d: float) -> np.ndarray:
    """A gyroscope ``d`` samples late: row ``k`` holds the rate of ``k − d`` (held at the ends)."""
    k = np.arange(len(g), dtype=float)
    return np.column_stack([np.interp(k - d, k, g[:, j]) for j in range(3)])


def _track(gyr: np.ndarray, acc: np.ndarray, **kw: object) -> position.TrackResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return position.track(gyr, acc, rate=RATE, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def walk() -> position.Walk:
    return position.simulate_walk(strides=20, rate=RATE, turn=0.1)


@pytest.mark.xfail(
    strict=True,
    reason="not identifiable: on a walk of identical strides a gyroscope bias explains the swing-end "
    "velocities of a delay as well (docs/position.md); with the MEMS model the estimate is 1.2-1.7 "
    "samples whatever the delay (so 1.5 is left out: it would pass by chance)",
)
@pytest.mark.parametrize("d", [0.0, -1.5, 3.0])
def test_an_injected_delay_is_recovered_on_a_mems_walk(walk: position.Walk, d: float) -> None:
    # the default MEMS error model (turn-on biases 0.5 °/s and 0.02 g, scale factors,
    # misalignment, noise, 40 Hz bandwidth), the walk's true stance mask
    rec = sim.simulate(walk.motion, sim.ImuErrors(), seed=3)
    r = _track(_late(rec.gyr, d), rec.acc, zupt=walk.stance, time_offset="auto")
    assert abs(r.info["time_offset"] * RATE - d) < BOUND_MEMS


@pytest.fixture(scope="module")
def varied() -> tuple[sim.Motion, np.ndarray]:
    """Four walks of 5 strides each, of different lengths, durations and pitch, one after the other."""
    ws = [
        position.simulate_walk(
            strides=5, rate=RATE, stride_length=length, stride_time=time, pitch=pitch, rest=0.5, turn=0.1
        )
        for length, time, pitch in ((0.8, 1.3, 0.3), (1.4, 1.1, 0.5), (1.8, 0.9, 0.8), (1.1, 1.2, 0.4))
    ]
    return sim.concatenate(*[w.motion for w in ws]), np.concatenate([w.stance for w in ws])


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("d", [0.0, 1.5, -1.5, 3.0])
def test_an_injected_delay_is_recovered_on_a_varied_mems_walk(
    varied: tuple[sim.Motion, np.ndarray], d: float, seed: int
) -> None:
    # strides of different speeds make the delay observable against the biases (a delay's
    # swing-end velocity grows with the swing's rotation and acceleration, a bias's with its time)
    motion, stance = varied
    rec = sim.simulate(motion, sim.ImuErrors(), seed=seed)
    for mask in (stance, None):  # the walk's stance, and the detector's
        r = _track(_late(rec.gyr, d), rec.acc, zupt=mask, time_offset="auto")
        assert abs(r.info["time_offset"] * RATE - d) < BOUND_VARIED


@pytest.mark.parametrize("d", [0.0, 1.5, -1.5, 3.0])
def test_an_injected_delay_is_recovered_from_ideal_signals(walk: position.Walk, d: float) -> None:
    # with the walk's stance mask, and with the detector's (whose stance edges differ)
    rec = walk.ideal()
    r = _track(_late(rec.gyr, d), rec.acc, zupt=walk.stance, time_offset="auto")
    assert abs(r.info["time_offset"] * RATE - d) < BOUND_IDEAL
    r = _track(_late(rec.gyr, d), rec.acc, time_offset="auto")
    assert abs(r.info["time_offset"] * RATE - d) < BOUND_DETECTED


def test_no_delay_gives_zero_and_the_exact_track(walk: position.Walk) -> None:
    rec = walk.ideal()
    r = _track(rec.gyr, rec.acc, zupt=walk.stance, time_offset="auto")
    assert abs(r.info["time_offset"] * RATE) < 0.02
    assert np.abs(r.pos - walk.motion.pos)[walk.stance].max() < 1e-3


def test_a_given_offset_is_the_gyroscope_resampled(walk: position.Walk) -> None:
    rec = walk.ideal()
    late = _late(rec.gyr, 2.0)
    fixed = _track(late, rec.acc, zupt=walk.stance, time_offset=2.0 / RATE)
    by_hand = _track(_late(late, -2.0), rec.acc, zupt=walk.stance)
    assert fixed.info["time_offset"] == pytest.approx(2.0 / RATE)
    np.testing.assert_allclose(fixed.pos, by_hand.pos, atol=1e-9)
    off = _track(late, rec.acc, zupt=walk.stance)
    assert off.info["time_offset"] == 0.0
    # the correction is what brings the track back
    err = [np.abs(x.pos - walk.motion.pos)[walk.stance].max() for x in (off, fixed)]
    assert err[1] < 1e-3 < err[0]


def test_too_few_swings_give_no_offset() -> None:
    w = position.simulate_walk(strides=4, rate=RATE)
    rec = w.ideal()
    r = _track(_late(rec.gyr, 2.0), rec.acc, zupt=w.stance, time_offset="auto")
    assert r.info["time_offset"] == 0.0


@pytest.mark.parametrize("bad", ["soon", float("nan"), np.inf])
def test_a_bad_time_offset_names_the_argument(walk: position.Walk, bad: object) -> None:
    rec = walk.ideal()
    with pytest.raises(errors.ImuflowError, match="time_offset"):
        position.track(rec.gyr, rec.acc, rate=RATE, time_offset=bad)  # type: ignore[arg-type]
    with pytest.raises(errors.DTypeError, match="time_offset"):
        position.track(rec.gyr, rec.acc, rate=RATE, time_offset=[1.0])  # type: ignore[arg-type]


def test_track_many_takes_the_offset_as_track(walk: position.Walk) -> None:
    from imuflow.recording import Recording

    rec = walk.ideal()
    late = _late(rec.gyr, 1.5)
    one = _track(late, rec.acc, time_offset="auto")
    (many,) = position.track_many([Recording(gyr=late, acc=rec.acc, rate=RATE)], time_offset="auto")
    assert isinstance(many, position.TrackResult)
    assert many.info["time_offset"] == one.info["time_offset"]
    np.testing.assert_array_equal(many.pos, one.pos)


#: Measured: errors ≤ 0.20 samples with the stance mask, ≤ 0.29 with the detector (the prior on
#: the biases pulls the estimate towards 0 by 7-10 %).
BOUND_IDEAL = 0.25
BOUND_DETECTED = 0.35
BOUND_MEMS = 0.5
#: Measured: errors ≤ 0.08 samples with the stance mask, ≤ 0.11 with the detector (seeds 3, 4).
BOUND_VARIED = 0.2


def test_the_offset_sd_tells_an_unobservable_offset(
    walk: position.Walk, varied: tuple[sim.Motion, np.ndarray]
) -> None:
    # measured: 2.4 samples on the uniform walk, 0.16 on the varied one (MEMS model, d = 1.5)
    motion, _ = varied
    sd = []
    for m in (walk.motion, motion):
        rec = sim.simulate(m, sim.ImuErrors(), seed=3)
        sd.append(_track(_late(rec.gyr, 1.5), rec.acc, time_offset="auto").info["time_offset_sd"] * RATE)
    assert sd[0] > 1.0 > 0.3 > sd[1]
    rec = walk.ideal()
    assert _track(rec.gyr, rec.acc, time_offset=0.01).info["time_offset_sd"] is None
    assert _track(rec.gyr, rec.acc).info["time_offset_sd"] is None
