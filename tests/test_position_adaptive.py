"""Position on gait the defaults were not shaped on: the adaptive stance detector, and the
outcome when no stance is found (flag, warning with the time span, bounded estimate)."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from imuflow import errors, position
from imuflow import simulate as sim

sys.path.insert(0, str(Path(__file__).parent))
import walking_data as W


def _pyshoe(name: str) -> dict[str, np.ndarray] | None:
    d = W.walking_dir()
    f = None if d is None else d / "pyshoe_vicon" / f"{name}.mat"
    if f is None or not f.is_file():
        return None
    import scipy.io as sio

    m = sio.loadmat(f, squeeze_me=True)
    imu = np.asarray(m["imu"], dtype=float)
    return {"acc": imu[:, :3].copy(), "gyr": imu[:, 3:6].copy(), "ts": np.asarray(m["ts"], dtype=float)}


def _running_foot(n: int = 4000, rate: float = 200.0, floor: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """A foot whose quietest samples still turn at ``floor`` rad/s (as in running)."""
    t = np.arange(n) / rate
    gyr = np.zeros((n, 3))
    gyr[:, 1] = floor + 6.0 * np.sin(np.pi * t / 0.7) ** 2
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    return gyr, acc


def test_adaptive_is_the_default_and_shoe_stays_as_published() -> None:
    assert position.Detector().kind == "adaptive"
    gyr, acc = _running_foot()
    a = position.detect(gyr, acc, rate=200.0)
    s = position.detect(gyr, acc, rate=200.0, kind="shoe")
    # same statistic; the fixed threshold is the published γ, the adaptive one stays in bounds
    np.testing.assert_array_equal(a.stat, s.stat)
    assert np.all(s.threshold == position.Detector().gamma)
    np.testing.assert_array_equal(s.mask, s.stat < position.Detector().gamma)
    d = position.Detector()
    assert np.all((a.threshold >= d.gamma_min) & (a.threshold <= d.gamma_max))
    assert not s.mask.any() and 0 < a.mask.mean() < 0.4


def test_adaptive_threshold_is_ratio_times_the_window_minimum() -> None:
    from scipy.ndimage import minimum_filter1d

    gyr, acc = _running_foot(floor=0.3)
    d = position.Detector(ratio=3.0, stride_window=1.0, gamma_min=1e3, gamma_max=1e7)
    r = d.detect(gyr, acc, rate=200.0)
    ref = np.clip(3.0 * minimum_filter1d(r.stat, 2 * 100 + 1, mode="nearest"), 1e3, 1e7)
    np.testing.assert_allclose(r.threshold, ref, rtol=1e-12)
    np.testing.assert_array_equal(r.mask, r.stat < r.threshold)


def _crawl(n: int = 6000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A slow foot at 200 Hz: a 3 s cycle of 0.6 s still, 0.4 s fast, 1.6 s slow (0.2 rad/s,
    the quietest part of any 1.5 s window inside it), 0.4 s fast."""
    p = (np.arange(n) / 200.0) % 3.0
    w = np.where(p < 0.6, 0.0, np.where((p < 1.0) | (p >= 2.6), 3.0, 0.2))
    gyr = np.c_[np.zeros(n), w, np.zeros(n)]
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    return gyr, acc, (p > 1.4) & (p < 2.2)


def test_stride_periods_widen_the_window_to_the_gaits_period() -> None:
    from scipy.ndimage import minimum_filter1d

    gyr, acc, slow = _crawl()
    fixed = position.Detector(stride_periods=None).detect(gyr, acc, rate=200.0)
    assert fixed.stride_window == 1.5 and fixed.mask[slow].mean() > 0.9
    d = position.Detector(stride_periods=1.25)
    r = d.detect(gyr, acc, rate=200.0)
    assert abs(r.stride_window - 3.75) < 0.1
    # the period is known from the past (two 3 s cycles in most of the last five estimates,
    # one a second): from 11 s on the window is 1.25 × 3 s
    m = round(r.stride_window * 200.0) // 2
    ref = np.clip(2.0 * minimum_filter1d(r.stat, 2 * m + 1, mode="nearest"), 1e4, 1e6)
    np.testing.assert_array_equal(r.threshold[2200:-m], ref[2200:-m])
    assert np.array_equal(r.threshold[:1000], fixed.threshold[:1000])  # before any period
    assert not r.mask[2200:][slow[2200:]].any() and r.mask[gyr[:, 1] == 0.0].mean() > 0.9
    # the default, one period, holds a 3 s window there (but in the last cycle, whose next
    # stance is past the end)
    default = position.Detector().detect(gyr, acc, rate=200.0)
    assert abs(default.stride_window - 3.0) < 0.1 and not default.mask[2200:-600][slow[2200:-600]].any()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = position.track(gyr, acc, rate=200.0, detector=d)
        base = position.track(gyr, acc, rate=200.0, detector=position.Detector(stride_periods=None))
    assert res.info["stride_window"] == r.stride_window and base.info["stride_window"] == 1.5
    np.testing.assert_array_equal(res.zupt, r.mask)
    from imuflow.recording import Recording

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (many,) = position.track_many([Recording(gyr=gyr, acc=acc, rate=200.0)], detector=d)
    assert isinstance(many, position.TrackResult) and many.info["stride_window"] == r.stride_window
    np.testing.assert_array_equal(many.pos, res.pos)
    # the fixed detectors ignore it
    shoe = position.Detector(kind="shoe", stride_periods=1.25)
    assert shoe.detect(gyr, acc, rate=200.0).stride_window == 1.5


def test_adaptive_settings_are_checked() -> None:
    gyr, acc = _running_foot(100)
    with pytest.raises(errors.ImuflowError, match="gamma_max"):
        position.detect(gyr, acc, rate=200.0, gamma_min=1e6, gamma_max=1e5)
    with pytest.raises(errors.ImuflowError, match="ratio"):
        position.detect(gyr, acc, rate=200.0, ratio=0.0)
    with pytest.raises(errors.ImuflowError, match="stride_window"):
        position.detect(gyr, acc, rate=200.0, stride_window=float("nan"))
    with pytest.raises(errors.ImuflowError, match="stride_periods"):
        position.detect(gyr, acc, rate=200.0, stride_periods=0.0)


def test_a_stance_gap_is_flagged_warned_and_bounded() -> None:
    walk = position.simulate_walk(strides=12, rate=200.0)
    rec = sim.simulate(walk.motion, sim.ImuErrors(), seed=3)
    z = walk.stance.copy()
    t = np.arange(len(z)) / 200.0
    gap = (t > 5.0) & (t < 10.0)
    z[gap] = False  # the detector "misses" four stances
    with pytest.warns(UserWarning, match=r"longer than 2 s in 1 span\(s\) \(4\.\d\d–(9|10)\.\d\d s\)"):
        res = position.track(rec.gyr, rec.acc, rate=200.0, zupt=z)
    assert res.unaided[gap].all() and not res.unaided[t < 4.0].any() and not res.unaided[t > 11.0].any()
    (a, b), *rest = res.info["unaided_spans"]
    assert not rest and 4.0 < a < 5.0 and 9.9 <= b < 10.6
    # bounded: with the pseudo-measurement switched (almost) off, the same gap drifts further
    off = position.EskfSettings(unaided_noise=1e6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loose = position.track(rec.gyr, rec.acc, rate=200.0, zupt=z, eskf=off, smooth=False)
        held = position.track(rec.gyr, rec.acc, rate=200.0, zupt=z, smooth=False)
    e_h = np.abs(held.pos - walk.motion.pos)[gap].max()
    e_l = np.abs(loose.pos - walk.motion.pos)[gap].max()
    assert np.isfinite(held.pos).all() and e_h < e_l


def test_no_stance_at_all_is_a_clear_outcome() -> None:
    gyr, acc = W.waving_wrist(turn=3.0)  # a wrist waving, never below 2 rad/s
    with pytest.warns(UserWarning, match="No zero-velocity sample found"):
        res = position.track(gyr, acc, rate=100.0)
    assert not res.info["rest_found"] and res.unaided.all() and not res.zupt.any()
    assert np.isfinite(res.pos).all()
    assert len(res.strides) == 0


def test_a_wrist_passed_to_the_foot_tracker_is_flagged() -> None:
    # slower waving: its quietest instants may pass for a stance, but the long spans between
    # them are flagged (no periodic stance), never an unflagged track
    gyr, acc = W.waving_wrist(turn=1.0)
    with pytest.warns(UserWarning, match="not aided by stance"):
        res = position.track(gyr, acc, rate=100.0)
    assert res.unaided.mean() > 0.5 and np.isfinite(res.pos).all()


def test_nan_rows_inside_a_stance_and_saturated_rows_stay_finite() -> None:
    walk = position.simulate_walk(strides=6, rate=200.0)
    rec = walk.ideal()
    gyr, acc = rec.gyr.copy(), rec.acc.copy()
    k = int(np.flatnonzero(walk.stance)[500])
    gyr[k : k + 5] = np.nan  # missing rows in a stance
    acc[k + 2] = np.nan
    j = int(np.flatnonzero(walk.stance)[800])
    gyr[j : j + 5] = 8.0  # saturated rows (at an 8 rad/s range) inside another stance
    with pytest.warns(UserWarning):
        res = position.track(gyr, acc, rate=200.0, gyr_range=8.0)
    assert np.isfinite(res.pos).all() and not res.zupt[k : k + 5].any() and not res.zupt[j : j + 5].any()
    assert res.info["missing"] == 5 and res.info["saturated"] == 5
    assert len(res.strides) == 6  # the interrupted stances are not split into extra strides
    np.testing.assert_allclose(res.strides.length, 1.4, atol=0.03)


def test_a_foot_at_50_hz_still_tracks() -> None:
    # 50 Hz: the 0.05 s window is 3 samples, the stride window 75; the walk is still tracked
    walk = position.simulate_walk(strides=8, rate=50.0)
    rec = sim.simulate(walk.motion, sim.ImuErrors(), seed=2)
    res = position.track(rec.gyr, rec.acc, rate=50.0)
    assert not res.unaided.any()
    assert len(res.strides) == 8
    assert np.linalg.norm(res.pos[-1, :2] - walk.motion.pos[-1, :2]) < 0.05 * position.distance(
        walk.motion.pos
    )


@pytest.mark.parametrize("name", ["2017-11-27-11-19-16", "2017-12-15-18-03-05"])
def test_pyshoe_running_with_defaults(name: str) -> None:
    d = _pyshoe(name)
    if d is None:
        pytest.skip("PyShoe VICON data not found ($IMUFLOW_WALKING_DIR/pyshoe_vicon)")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no span without stance on a running foot
        res = position.track(d["gyr"], d["acc"], timestamps=d["ts"])
    assert not res.unaided.any() and len(res.strides) > 20
    # initial attitude from the first still window, with the sensor's z pointing down
    up = position.remove_gravity(res.quat[:50], d["acc"][:50])
    assert np.abs(up.mean(0)).max() < 0.3
    # the fixed OpenShoe SHOE misses those stances: flagged and warned, never silent
    with pytest.warns(UserWarning, match="not aided by stance"):
        s = position.track(d["gyr"], d["acc"], timestamps=d["ts"], detector=position.Detector(kind="shoe"))
    assert s.unaided.mean() > 0.5


def test_track_many_is_each_own_call_and_reports_the_bad_one() -> None:
    import imuflow
    from imuflow.recording import Recording

    recs = []
    for seed, rate in ((1, 100.0), (2, 200.0), (3, 400.0)):
        walk = position.simulate_walk(strides=5, rate=rate, turn=0.1)
        r = sim.simulate(walk.motion, sim.ImuErrors(), seed=seed)
        recs.append(Recording(gyr=r.gyr, acc=r.acc, rate=rate))
    bad = Recording(gyr=np.full_like(recs[0].gyr, np.inf), acc=recs[0].acc, rate=100.0)
    ts = Recording(gyr=recs[1].gyr, acc=recs[1].acc, timestamps=np.arange(len(recs[1].acc)) / 200.0)
    imuflow.set_num_threads(2)
    try:
        out = position.track_many([recs[0], bad, recs[1], ts, recs[2]], smooth=False)
    finally:
        imuflow.set_num_threads(0)
    assert isinstance(out[1], errors.NonFiniteError) and "gyr" in str(out[1])
    for got, rec in zip([out[0], out[2], out[3], out[4]], [recs[0], recs[1], ts, recs[2]], strict=True):
        assert isinstance(got, position.TrackResult)
        one = position.track(rec.gyr, rec.acc, rate=rec.rate, timestamps=rec.timestamps, smooth=False)
        np.testing.assert_array_equal(got.pos, one.pos)
        np.testing.assert_array_equal(got.unaided, one.unaided)
        np.testing.assert_array_equal(got.strides.length, one.strides.length)
    with pytest.raises(errors.ImuflowError, match="zupt"):
        position.track_many(recs, zupt=np.ones(10, bool))


@pytest.mark.parametrize("mount", [[180.0, 0.0, 0.0], [0.0, 90.0, 0.0], [30.0, -120.0, 45.0]])
def test_initial_attitude_from_the_first_still_window_whatever_the_mounting(mount: list[float]) -> None:
    from scipy.spatial.transform import Rotation

    walk = position.simulate_walk(strides=6, rate=200.0, turn=0.1)
    rec = walk.ideal()
    r = Rotation.from_euler("xyz", mount, degrees=True).inv()  # e.g. z down (PyShoe's mounting)
    res = position.track(r.apply(rec.gyr), r.apply(rec.acc), rate=200.0)
    e = position.position_errors(res.pos, walk.motion.pos)
    assert e.max() < 0.02 and not res.unaided.any() and len(res.strides) == 6


def test_repeated_detector_calls_reuse_their_pages_and_stay_exact() -> None:
    """The binding keeps freed buffers of 256 KB–4 MB for the next allocation of the same size
    (``alloc.rs``): a second detection over 1.5·10⁵ samples faults in far fewer fresh pages
    than the first, and its result is bit for bit that of a later call on the same data (nothing
    of the first call's values is left in the reused memory)."""
    resource = pytest.importorskip("resource")

    def faults() -> int:
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

    rng = np.random.default_rng(3)
    n = 150_007  # a length no other test uses, so the first call finds no kept buffer
    gyr = [rng.normal(0, 2.0, (n, 3)) * (np.arange(n) % 200 > 80)[:, None] for _ in range(2)]
    acc = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.5, (n, 3))
    det = position.Detector()
    f0 = faults()
    first = det.detect(gyr[0], acc, rate=200.0)
    f1 = faults()
    del first
    second = det.detect(gyr[1], acc, rate=200.0)
    f2 = faults()
    again = det.detect(gyr[1].copy(), acc.copy(), rate=200.0)
    for name in ("stat", "threshold", "mask"):
        np.testing.assert_array_equal(getattr(second, name), getattr(again, name))
    if f1 - f0 < 100:
        pytest.skip("the first call faulted in no fresh pages here: nothing to compare")
    assert f2 - f1 < (f1 - f0) / 4, (f1 - f0, f2 - f1)
