"""position.Tracker: chunks in, the causal estimate of one ``track(..., smooth=False)`` out, bit
for bit; pickling mid-stream; bad input as ``track`` treats it."""

from __future__ import annotations

import itertools
import pickle
import warnings

import numpy as np
import pytest
import walking_data as W

from imuflow import position
from imuflow import simulate as sim
from imuflow.errors import ImuflowError

FIELDS = ("pos", "vel", "quat", "zupt", "stat", "pos_sd", "time")


def walk(strides: int = 8, rate: float = 200.0, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    w = position.simulate_walk(strides=strides, rate=rate, turn=0.1)
    rec = sim.simulate(w.motion, sim.ImuErrors(), seed=seed)
    return rec.gyr.copy(), rec.acc.copy()


def stream(tr: position.Tracker, gyr, acc, cuts, ts=None) -> dict[str, np.ndarray]:
    parts = []
    edges = [0, *sorted(set(cuts)), len(acc)]
    for a, b in itertools.pairwise(edges):
        kw = {} if ts is None else {"timestamps": ts[a:b]}
        parts.append(tr.update(gyr[a:b], acc[a:b], **kw))
    parts.append(tr.finish())
    start = parts[0].first_row
    for p in parts:
        assert p.first_row == start
        start += len(p)
    return {f: np.concatenate([getattr(p, f) for p in parts]) for f in (*FIELDS, "unaided")}


def causal_unaided(zupt: np.ndarray, t: np.ndarray, max_unaided: float) -> np.ndarray:
    out = np.zeros(len(zupt), bool)
    start = None
    for k, z in enumerate(zupt):
        if z:
            start = None
            continue
        start = t[k] if start is None else start
        out[k] = t[k] - start > max_unaided
    return out


def assert_same(got: dict[str, np.ndarray], one: position.TrackResult, max_unaided: float = 2.0) -> None:
    for f in FIELDS:
        a, b = got[f], getattr(one, f)
        assert a.shape == b.shape, f
        # bit for bit (NaN statistics compare equal by their bits)
        assert np.array_equal(a.view(np.uint8), np.ascontiguousarray(b).view(np.uint8)), f
    # the streamed unaided flag is the causal one (on the kept rows; dropped rows take theirs)
    assert np.array_equal(got["unaided"], causal_unaided(one.zupt, one.time, max_unaided) & ~one.zupt)


def stance_boundaries(zupt: np.ndarray) -> list[int]:
    inside = np.flatnonzero(zupt[1:-1] & zupt[:-2] & zupt[2:]) + 1
    return inside[:: max(1, len(inside) // 6)].tolist()


@pytest.mark.parametrize("chunk", [1, 7, 1000, "stance", "random"])
def test_chunks_equal_one_call_bit_for_bit(chunk) -> None:
    gyr, acc = walk()
    one = position.track(gyr, acc, rate=200.0, smooth=False)
    n = len(acc)
    if chunk == "stance":
        cuts = stance_boundaries(one.zupt)
    elif chunk == "random":
        rng = np.random.default_rng(3)
        cuts = np.unique(rng.integers(1, n, 40)).tolist()
    else:
        cuts = list(range(chunk, n, chunk))
    got = stream(position.Tracker(rate=200.0), gyr, acc, cuts)
    assert_same(got, one)


def test_timestamps_with_repeats_nan_rows_in_a_stance_and_saturation() -> None:
    gyr, acc = walk(strides=6)
    n = len(acc)
    ts = 100.0 + np.arange(n) / 200.0
    one0 = position.track(gyr, acc, rate=200.0, smooth=False)
    stance = np.flatnonzero(one0.zupt)
    k = int(stance[len(stance) // 2])
    gyr[k : k + 3] = np.nan  # NaN rows inside a stance
    acc[k + 1, 2] = np.nan
    gyr[5] = np.nan  # and near the start
    ts[300] = ts[299]  # a repeated row
    ts[600] = ts[598]  # going back
    gyr[900] = [0.0, 20.0, 0.0]  # saturated with gyr_range=20
    kw = {"gyr_range": 20.0, "detector": position.Detector(min_duration=0.03)}
    with warnings.catch_warnings(record=True) as w1:
        warnings.simplefilter("always")
        one = position.track(gyr, acc, timestamps=ts, smooth=False, **kw)
    assert one.info["repeated"] == 1 and one.info["backwards"] == 1 and one.info["missing"] == 4
    for cuts in ([k + 1, k + 2, 300, 301, 599, 600, 601], list(range(13, n, 13))):
        tr = position.Tracker(**kw)
        with warnings.catch_warnings(record=True) as w2:
            warnings.simplefilter("always")
            got = stream(tr, gyr, acc, cuts, ts=ts)
        assert_same(got, one)
        assert {k: tr.info[k] for k in ("repeated", "backwards", "missing", "saturated", "gaps")} == {
            k: one.info[k] for k in ("repeated", "backwards", "missing", "saturated", "gaps")
        }
        assert sum("do not increase" in str(x.message) for x in w2) >= 1
    assert any("do not increase" in str(x.message) for x in w1)


@pytest.mark.parametrize(
    "kw",
    [
        {"detector": position.Detector(kind="shoe")},
        {"detector": position.Detector(kind="combined", window=0.02)},
        {"eskf": position.EskfSettings(bias=True), "frame": "NED"},
        {"q0": [1.0, 0.0, 0.0, 0.0], "eskf": position.EskfSettings(level_noise=0.01)},
        {"detector": position.Detector(stride_periods=None)},
        {"detector": position.Detector(stride_periods=1.5, stride_window=0.5)},
    ],
)
def test_settings_take_effect_in_the_stream_as_in_one_call(kw) -> None:
    gyr, acc = walk(strides=5, rate=100.0, seed=2)
    one = position.track(gyr, acc, rate=100.0, smooth=False, **kw)
    got = stream(position.Tracker(rate=100.0, **kw), gyr, acc, list(range(37, len(acc), 37)))
    assert_same(got, one)


def _slow_then_fast() -> tuple[np.ndarray, np.ndarray]:
    """A foot at 200 Hz: 6 slow strides of 3.5 s (long stances), then 10 of 1.1 s, then 5 slow."""
    parts = []
    for k, (n, st, sw) in enumerate([(6, 3.5, 0.35), (10, 1.1, 0.6), (5, 3.5, 0.35)]):
        w = position.simulate_walk(strides=n, rate=200.0, stride_time=st, swing=sw, rest=0.5)
        rec = sim.simulate(w.motion, sim.ImuErrors(), seed=10 + k)
        parts.append((rec.gyr, rec.acc))
    return np.concatenate([g for g, _ in parts]), np.concatenate([a for _, a in parts])


def test_a_changing_stride_period_streams_bit_for_bit() -> None:
    gyr, acc = _slow_then_fast()
    d = position.Detector()
    det = d.detect(gyr, acc, rate=200.0)
    assert det.stride_window > 3.0  # widened on the slow strides
    one = position.track(gyr, acc, rate=200.0, smooth=False)
    rng = np.random.default_rng(3)
    cuts = sorted({*rng.integers(1, len(acc), 40).tolist(), *range(4000, 9000, 333)})
    assert_same(stream(position.Tracker(rate=200.0), gyr, acc, cuts), one)
    # pickled while the window narrows and widens
    for at in (4500, 5500, 8000):
        tr = position.Tracker(rate=200.0)
        first = tr.update(gyr[:at], acc[:at])
        rest = stream(pickle.loads(pickle.dumps(tr)), gyr[at:], acc[at:], [at // 3])
        assert np.array_equal(np.concatenate([first.pos, rest["pos"]]), one.pos), at


def test_pickle_mid_stream_resumes_exactly() -> None:
    gyr, acc = walk()
    n = len(acc)
    one = position.track(gyr, acc, rate=200.0, smooth=False)
    tr = position.Tracker(rate=200.0, detector=position.Detector(min_duration=0.6))
    with pytest.warns(UserWarning, match="not aided by stance"):  # as track warns below
        first = [tr.update(gyr[:777], acc[:777]), tr.update(gyr[777:1500], acc[777:1500])]
    blob = pickle.dumps(tr)
    again = pickle.loads(blob)
    assert again.info == tr.info and again.delay == tr.delay
    rest = stream(again, gyr[1500:], acc[1500:], [1, 2, 500])
    both = {f: np.concatenate([*(getattr(p, f) for p in first), rest[f]]) for f in FIELDS}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the long stances dropped leave a span unaided
        ref = position.track(gyr, acc, rate=200.0, smooth=False, detector=position.Detector(min_duration=0.6))
    for f in FIELDS:
        assert np.array_equal(both[f], getattr(ref, f)), f
    assert len(both["pos"]) == n and not np.array_equal(ref.zupt, one.zupt)  # min_duration acted
    # the original goes on the same way
    rest2 = stream(tr, gyr[1500:], acc[1500:], [])
    assert np.array_equal(rest2["pos"], rest["pos"])


def test_delay_is_the_look_ahead() -> None:
    tr = position.Tracker(rate=200.0)
    assert tr.delay is None
    gyr, acc = walk(strides=4)
    out = tr.update(gyr[:16], acc[:16])
    # at most half the SHOE window and half the widest stride window (stride_periods × 5 s)
    assert len(out) == 0 and tr.delay == pytest.approx((5 + 500) / 200.0)
    # after the initial attitude, the estimates lag the input by half the windows at that
    # sample: a walk's stride (1.1 s) is shorter than stride_window, 1.5 s (150 samples)
    tr.update(gyr[16:1500], acc[16:1500])
    assert tr.info["rows_out"] == 1500 - 155
    fixed = position.Tracker(rate=200.0, detector=position.Detector(stride_periods=None))
    fixed.update(gyr[:16], acc[:16])
    assert fixed.delay == pytest.approx((5 + 150) / 200.0)
    shoe = position.Detector(kind="shoe", min_duration=0.1)
    assert position.Tracker(rate=100.0, detector=shoe).delay is None


def test_no_stance_is_flagged_at_the_end() -> None:
    rng = np.random.default_rng(0)
    n = 1500
    gyr = rng.normal(0, 3.0, (n, 3))
    acc = rng.normal(0, 8.0, (n, 3)) + np.array([0.0, 0.0, 9.81])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = position.track(gyr, acc, rate=100.0, smooth=False)
    tr = position.Tracker(rate=100.0)
    assert len(tr.update(gyr, acc)) == 0  # nothing before the initial attitude
    with pytest.warns(UserWarning, match="No zero-velocity sample"):
        rest = tr.finish()
    assert len(rest) == n and np.array_equal(rest.pos, one.pos) and np.isfinite(rest.pos).all()
    assert rest.unaided[-1] and not tr.info["rest_found"]


def test_a_foot_at_50_hz_streams_as_one_call() -> None:
    # 50 Hz: the detector's window is 3 samples, the stride window 75 (as in track)
    gyr, acc = walk(strides=8, rate=50.0, seed=2)
    one = position.track(gyr, acc, rate=50.0, smooth=False)
    tr = position.Tracker(rate=50.0)
    got = stream(tr, gyr, acc, list(range(37, len(acc), 37)))
    assert_same(got, one)
    assert not got["unaided"].any() and np.isfinite(got["pos"]).all()


def test_a_wrist_streamed_is_flagged_and_warned_as_in_one_call() -> None:
    # no periodic stance: the spans between its quietest instants are flagged and warned, in
    # the stream (causally, once per span) as in one call
    gyr, acc = W.waving_wrist(turn=1.0)
    with pytest.warns(UserWarning, match="not aided by stance"):
        one = position.track(gyr, acc, rate=100.0, smooth=False)
    tr = position.Tracker(rate=100.0)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        got = stream(tr, gyr, acc, list(range(250, len(acc), 250)))
    assert_same(got, one)
    runs = int(np.sum(got["unaided"][1:] & ~got["unaided"][:-1]) + got["unaided"][0])
    flagged = [x for x in w if "not aided by stance" in str(x.message)]
    assert runs >= 1 and sum(str(x.message).count(" s") - 1 for x in flagged) >= 1
    assert got["unaided"].mean() > 0.4 and np.isfinite(got["pos"]).all()
    # pickled mid-span, the resumed tracker does not warn again for the same span
    tr2 = position.Tracker(rate=100.0)
    k = int(np.flatnonzero(got["unaided"])[0]) + 300
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr2.update(gyr[:k], acc[:k])
    tr3 = pickle.loads(pickle.dumps(tr2))
    with warnings.catch_warnings(record=True) as w3:
        warnings.simplefilter("always")
        part = tr3.update(gyr[k : k + 10], acc[k : k + 10])
    if len(part) and part.unaided[0]:
        assert not any("not aided" in str(x.message) for x in w3)


def test_a_hand_held_recording_streams_finite_and_flagged() -> None:
    # BROAD trial 16 (a hand-held IMU translated fast; no foot): finite in one call and streamed,
    # every run without stance over 2 s flagged and warned (docs/position.md: its quiet
    # instants pass for stances and the track drifts there, unflagged — a known limit)
    b = W.load_broad("16_")
    if b is None:
        pytest.skip("BROAD data not found ($IMUFLOW_BROAD_DIR)")
    gyr, acc, rate = b["imu_gyr"][:20000], b["imu_acc"][:20000], b["rate"]
    with pytest.warns(UserWarning, match="not aided by stance"):
        one = position.track(gyr, acc, rate=rate, smooth=False)
    tr = position.Tracker(rate=rate)
    with pytest.warns(UserWarning, match="not aided by stance"):
        got = stream(tr, gyr, acc, list(range(1000, len(acc), 1000)))
    assert_same(got, one)
    assert np.isfinite(got["pos"]).all() and got["unaided"].any()


def test_bad_input_as_track() -> None:
    gyr, acc = walk(strides=3)
    with pytest.raises(ImuflowError, match="rate"):
        position.Tracker().update(gyr, acc)
    with pytest.raises(ImuflowError, match="timestamps"):
        position.Tracker(rate=100.0).update(gyr, acc, timestamps=np.arange(len(acc)) / 100.0)
    with pytest.raises(ImuflowError, match="rate"):
        position.Tracker(rate=-1.0)
    with pytest.raises(ImuflowError, match="max_unaided"):
        position.Tracker(rate=100.0, max_unaided=0.0)
    with pytest.raises(ImuflowError, match="stride_periods"):
        position.Tracker(rate=100.0, detector=position.Detector(stride_periods=0.0))
    tr = position.Tracker(rate=200.0)
    tr.update(gyr[:500], acc[:500])
    state = tr.__getstate__()["state"].copy()
    bad = acc[500:600].copy()
    bad[3, 0] = np.inf
    with pytest.raises(ImuflowError, match="acc"):
        tr.update(gyr[500:600], bad)
    with pytest.raises(ImuflowError, match="gyr"):
        tr.update(gyr[500:600], acc[500:601])
    # an invalid chunk changes nothing
    assert np.array_equal(tr.__getstate__()["state"], state, equal_nan=True)
    tt = position.Tracker()
    with pytest.raises(ImuflowError, match="timestamps"):
        tt.update(gyr[:3], acc[:3], timestamps=[0.0, np.nan, 0.02])
    tr.finish()
    with pytest.raises(ImuflowError, match="finished"):
        tr.update(gyr[:3], acc[:3])
    with pytest.raises(ImuflowError, match="state"):
        tr._core.set_state(np.array([1.0, 2.0]))
    with pytest.raises(ImuflowError, match="no finite row"):
        t2 = position.Tracker(rate=100.0, q0=[1, 0, 0, 0])
        t2.update(np.full((20, 3), np.nan), acc[:20])
        t2.finish()


def test_one_row_chunks_and_a_single_row() -> None:
    gyr, acc = walk(strides=2, rate=100.0)
    tr = position.Tracker(rate=100.0)
    parts = [tr.update(gyr[k], acc[k]) for k in range(len(acc))]
    parts.append(tr.finish())
    pos = np.concatenate([p.pos for p in parts])
    assert np.array_equal(pos, position.track(gyr, acc, rate=100.0, smooth=False).pos)


def test_pyshoe_and_xio_recordings_stream_as_one_call() -> None:
    d = W.walking_dir()
    if d is None:
        pytest.skip("walking data absent (../shared/data/walking or $IMUFLOW_WALKING_DIR)")
    x = W.load_xio()
    if x is None:
        pytest.skip("x-io short walk absent")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = position.track(x["gyr"], x["acc"], timestamps=x["t"], smooth=False)
        rng = np.random.default_rng(5)
        cuts = np.unique(rng.integers(1, len(x["t"]), 60)).tolist()
        got = stream(position.Tracker(), x["gyr"], x["acc"], cuts, ts=x["t"])
    assert_same(got, one)
    mats = sorted((d / "pyshoe_vicon").glob("*.mat")) if (d / "pyshoe_vicon").is_dir() else []
    if mats:
        import scipy.io as sio

        m = sio.loadmat(mats[-1], squeeze_me=True)
        imu, ts = np.asarray(m["imu"], float), np.asarray(m["ts"], float)
        g, a = np.ascontiguousarray(imu[:, 3:6]), np.ascontiguousarray(imu[:, :3])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            one = position.track(g, a, timestamps=ts, smooth=False)
            got = stream(position.Tracker(), g, a, list(range(1000, len(ts), 1000)), ts=ts)
        assert_same(got, one)
    # the crawl, whose stride window widens to its 3.5 s stride period as it goes
    crawl = d / "pyshoe_vicon" / "2018-02-09-11-19-39.mat"
    if crawl.is_file():
        import scipy.io as sio

        m = sio.loadmat(crawl, squeeze_me=True)
        imu, ts = np.asarray(m["imu"], float), np.asarray(m["ts"], float)
        g, a = np.ascontiguousarray(imu[:, 3:6]), np.ascontiguousarray(imu[:, :3])
        assert position.detect(g, a, timestamps=ts).stride_window > 3.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            one = position.track(g, a, timestamps=ts, smooth=False)
            got = stream(position.Tracker(), g, a, list(range(777, len(ts), 777)), ts=ts)
        assert_same(got, one)
