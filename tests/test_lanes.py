"""The lane-parallel engine (rust/imuflow/src/filters/lanes): every lane's output is the
single-stream output bit for bit; stacked windows; scoring in the core.

Scores computed in the core use arctangent forms of the BROAD errors and a running sum; they
agree with :mod:`imuflow.metrics` (arccosines, NumPy's pairwise sums) within the bound stated
here: ``|core − numpy| ≤ 1e-9 · value + 1e-9`` degrees.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import imuflow
from imuflow import evaluate as ev
from imuflow import filters, metrics, simulate
from imuflow.errors import NonFiniteError, ShapeError

TOL_REL, TOL_ABS = 1e-9, 1e-9  # degrees: the stated bound of core scores against metrics.py


def recordings(k: int = 5) -> list[imuflow.Recording]:
    out = []
    for s in range(k):
        rec = simulate.simulate(simulate.random_motion(6.0 + 1.7 * s, 100.0, seed=s), seed=s)
        gyr, acc, mag = rec.gyr.copy(), rec.acc.copy(), rec.mag.copy()
        gyr[17 + s] = np.nan  # missing rows take the scalar path for their lane
        acc[40 + s] = np.nan
        mag[60 : 63 + s] = np.nan
        out.append(dataclasses.replace(rec, gyr=gyr, acc=acc, mag=mag, name=f"sim{s}"))
    return out


def same(a: filters.FilterResult, b: filters.FilterResult) -> bool:
    # A StackedResult keeps no σ yet (the Kalman filter's FilterResult.sigma): compare the rest.
    if a.sigma is None:
        b = dataclasses.replace(b, sigma=None)
    return a.quat.tobytes() == b.quat.tobytes() and a.bias.tobytes() == b.bias.tobytes() and a == b


LANE_FILTERS = [
    filters.ComplementaryFilter(),
    filters.ComplementaryFilter(tau_acc=0.5, acc_lp_order=1, mag_rejection=False, frame="NED"),
    filters.ComplementaryFilter(rest_detection=False, acc_gate=0.3, tau_bias_motion=40.0),
    filters.Madgwick(beta=0.05),
    filters.Madgwick(beta=0.3, frame="NED"),
    filters.Mahony(kp=0.5, ki=0.01),
    filters.Mahony(kp=2.0, ki=0.0, frame="NWU"),
]


@pytest.fixture(autouse=True)
def _restore_simd():
    before = imuflow.simd_level()[0]
    yield
    imuflow.set_simd(before)


@pytest.mark.parametrize("f", LANE_FILTERS, ids=repr)
@pytest.mark.parametrize("six_d", [False, True])
def test_run_many_lanes_equal_single_runs_bit_for_bit(f, six_d):
    recs = recordings(11)  # more than one group of 8, of different lengths
    if six_d:
        recs = [dataclasses.replace(r, mag=None) for r in recs]
    lanes = isinstance(f, (filters.Madgwick, filters.Mahony)) and imuflow.simd_level()[0] != "scalar"
    assert f.engine == ("lanes" if lanes else "single")
    many = filters.run_many(f, recs)
    for r, m in zip(recs, many, strict=True):
        assert same(m, f.copy().run(r))


def test_mixed_9d_6d_and_timestamps_in_one_call():
    recs = recordings(6)
    recs[1] = dataclasses.replace(recs[1], mag=None)
    t = np.cumsum(np.full(len(recs[2]), 0.01) + 0.001 * np.sin(np.arange(len(recs[2]))))
    recs[2] = dataclasses.replace(recs[2], rate=None, timestamps=t)
    f = filters.Mahony()
    for r, m in zip(recs, filters.run_many(f, recs), strict=True):
        assert same(m, f.run(r))


def test_scalar_level_runs_single_with_the_same_bits():
    recs = recordings(3)
    f = filters.Madgwick()
    lanes = filters.run_many(f, recs)
    imuflow.set_simd("scalar")
    assert f.engine == "single"
    for a, b in zip(lanes, filters.run_many(f, recs), strict=True):
        assert same(a, b)


def test_filters_without_a_lane_kernel_say_so():
    # The ComplementaryFilter's kernel is bit-identical (the core's tests) but not yet faster
    # than one stream, so it is not used by default; the Kalman filter has none yet.
    assert filters.ComplementaryFilter().engine == "single"
    assert filters.KalmanFilter().engine == "single"
    assert filters.GyroIntegrator().engine == "single"


@pytest.mark.parametrize(
    "f", [*LANE_FILTERS, filters.ComplementaryFilter(), filters.KalmanFilter()], ids=repr
)
def test_stacked_windows_equal_single_runs(f):
    rec = recordings(1)[0]
    r, n = 10, 57
    g, a, m = (x[: r * n].reshape(r, n, 3).copy() for x in (rec.gyr, rec.acc, rec.mag))
    g[3, 20] = np.inf  # a bad window: reported, the others kept
    out = f.run_stacked(g, a, m, rate=100.0)
    assert out.quat.shape == (r, n, 4) and out.flags.shape == (r, n) and len(out) == r
    assert out.ok.tolist() == [i != 3 for i in range(r)]
    assert isinstance(out.errors[3], NonFiniteError) and np.isnan(out.quat[3]).all()
    with pytest.raises(NonFiniteError):
        out.window(3)
    for i in range(r):
        if i != 3:
            assert same(out.window(i), f.copy().run(g[i], a[i], m[i], rate=100.0))
    six = f.run_stacked(g[:2], a[:2], rate=100.0)
    assert same(six.window(1), f.copy().run(g[1], a[1], rate=100.0))
    t = np.tile(np.arange(n) * 0.01, (2, 1))
    ts = f.run_stacked(g[:2], a[:2], m[:2], timestamps=t)
    assert same(ts.window(0), f.copy().run(g[0], a[0], m[0], timestamps=t[0]))


def test_stacked_checks_shapes():
    f = filters.Madgwick()
    with pytest.raises(ShapeError, match=r"\(R, N, 3\)"):
        f.run_stacked(np.zeros((10, 3)), np.zeros((10, 3)), rate=100.0)
    with pytest.raises(ShapeError, match="shape of `gyr`"):
        f.run_stacked(np.zeros((2, 10, 3)), np.zeros((2, 9, 3)), rate=100.0)


def reference_scores(q, rec, remove, stat):
    s = metrics.scored_errors(q[rec.mask], rec.quat[rec.mask], remove_heading=remove)
    vals = [metrics.statistic(getattr(s, e), stat) for e in ("total", "heading", "inclination")]
    return vals, s.heading_offset


@pytest.mark.parametrize("name", ["madgwick", "mahony", "complementary"])
@pytest.mark.parametrize("mag", [True, False])
def test_core_scores_match_metrics_within_the_stated_bound(name, mag):
    recs = recordings(3)
    for r in recs:  # a mask with gaps, as BROAD's movement phases
        r.valid = np.arange(len(r)) % 50 > 5
    grid = {
        "madgwick": {"beta": [0.02, 0.1, 0.4]},
        "mahony": {"kp": [0.1, 0.5, 2.0]},
        "complementary": {"tau_acc": [1.0, 3.0]},
    }[name]
    mets = ["total", "heading", "inclination", "total_max", "heading_mean", "inclination_p95"]
    res = ev.evaluate(name, recs, grid, metrics=mets, mag=mag, workers=2)
    cls = filters.FILTERS[name]
    ((k, vals),) = grid.items()
    for setting, v in enumerate(vals):
        for rec in recs:
            f = cls(**{k: v})
            q = f.run(rec.gyr, rec.acc, rec.mag if mag else None, rate=rec.rate).quat
            for stat, suffix in (("rmse", ""), ("max", "_max"), ("mean", "_mean"), ("p95", "_p95")):
                want, off = reference_scores(q, rec, not mag, stat)
                for e, w in zip(("total", "heading", "inclination"), want, strict=True):
                    m = e + suffix
                    if m not in mets:
                        continue
                    got = [
                        row["value"]
                        for row in res.rows
                        if row["trial"] == rec.name and row["setting"] == setting and row["metric"] == m
                    ]
                    assert abs(got[0] - w) <= TOL_REL * abs(w) + TOL_ABS, (m, got[0], w)
            run = next(x for x in res.runs if x["trial"] == rec.name and x["setting"] == setting)
            if mag:
                assert run["heading_offset"] is None
            else:
                assert abs(run["heading_offset"] - off) <= 1e-9 * abs(off) + 1e-9


def test_grid_errors_are_reported_per_run():
    recs = recordings(2)
    bad = dataclasses.replace(
        recs[1], gyr=np.where(np.arange(len(recs[1]))[:, None] == 5, np.inf, recs[1].gyr)
    )
    res = ev.evaluate("madgwick", [recs[0], bad], {"beta": [0.1, 0.2]}, workers=1, on_error="nan")
    errs = {(r["trial"], r["setting"]): r["error"] for r in res.runs}
    assert errs[(recs[0].name, 0)] is None and errs[(recs[0].name, 1)] is None
    assert "NonFiniteError" in errs[(bad.name, 0)] and "NonFiniteError" in errs[(bad.name, 1)]
