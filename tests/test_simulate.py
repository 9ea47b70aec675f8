"""Tests of imuflow.simulate: ideal signals against NumPy/scipy references of the same equations,
and each error term against its definition, with tolerances from sampling theory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import strapdown
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from imuflow import _core, errors
from imuflow import simulate as sim

IDEAL = sim.ImuErrors.ideal


def _rot(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(q[:, [1, 2, 3, 0]])


def _angle(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return 2 * np.arccos(np.clip(np.abs(np.sum(p * q, axis=1)), 0, 1))


def test_ideal_gyro_integrates_back_to_the_truth():
    m = sim.random_motion(20.0, 100.0, seed=3, peak_rate=4.0)
    g = sim.ideal(m).gyr
    for back in (strapdown(m.quat[0], g, m.rate), _core.sim_integrate(m.quat[0], g, m.rate)):
        # arccos loses precision near 1; compare with the relative rotation's vector part instead.
        rel = _rot(back).inv() * _rot(m.quat)
        assert np.abs(rel.as_rotvec()).max() < 1e-9
    # The last row uses the motion's next orientation: exact too.
    after = strapdown(m.quat[-1], np.vstack([g[-1:], g[-1:]]), m.rate)[1]
    rel = _rot(after[None]).inv() * _rot(m.next_quat[None])
    assert np.abs(rel.as_rotvec()).max() < 1e-9


@pytest.mark.parametrize("frame", ["ENU", "NED"])
def test_specific_force_and_field_match_a_scipy_reference(frame):
    m = sim.random_motion(5.0, 50.0, seed=7, peak_acc=6.0, bandwidth=3.0)
    f = sim.MagneticField(strength=48.0, dip=np.radians(64.0), declination=np.radians(-3.0))
    s = sim.ideal(m, frame=frame, gravity=9.81, field=f)
    g_g = np.array([0, 0, -9.81]) if frame == "ENU" else np.array([0, 0, 9.81])
    ref = _rot(m.quat).inv().apply(m.acc - g_g)
    np.testing.assert_allclose(s.acc, ref, atol=1e-12)
    north, east, down = (
        48 * np.cos(f.dip) * np.cos(f.declination),
        48 * np.cos(f.dip) * np.sin(f.declination),
        48 * np.sin(f.dip),
    )
    m_g = np.array([east, north, -down]) if frame == "ENU" else np.array([north, east, down])
    np.testing.assert_allclose(s.mag, _rot(m.quat).inv().apply(m_g), atol=1e-12)


def test_rest_reads_plus_g_along_up_whatever_the_orientation():
    q = Rotation.from_euler("ZYX", [30, 90, 0], degrees=True).as_quat()[[3, 0, 1, 2]]
    s = sim.ideal(sim.stationary(1.0, quat=q))
    # Pitched 90° about y: the sensor's −x axis points up.
    np.testing.assert_allclose(s.acc, np.tile([-9.81, 0, 0], (100, 1)), atol=1e-12)
    np.testing.assert_array_equal(s.gyr, 0.0)


def test_fig8_is_a_pitch_about_sensor_y_with_the_stated_angle():
    m = sim.seed_fig8(20.0, 100.0, amplitude=1.0, period=4.0, rest=2.0)
    t = np.arange(len(m) + 1) / 100.0
    tau = np.clip(t - 2.0, 0, 16.0)
    theta = np.sin(2 * np.pi * tau / 4.0) * np.sin(np.pi * tau / 16.0)
    g = sim.ideal(m).gyr
    np.testing.assert_allclose(g[:, 1], np.diff(theta) * 100.0, atol=1e-9)
    np.testing.assert_array_equal(g[:, [0, 2]], 0.0)
    assert m.rate == 100.0


def test_random_motion_has_its_peaks_and_is_band_limited():
    m = sim.random_motion(60.0, 100.0, seed=11, peak_rate=2.5, peak_acc=4.0, bandwidth=2.0)
    g = sim.ideal(m).gyr
    assert np.linalg.norm(g, axis=1).max() == pytest.approx(2.5, rel=1e-9)
    assert np.linalg.norm(m.acc, axis=1).max() == pytest.approx(4.0, rel=1e-12)
    spec = np.abs(np.fft.rfft(g - g.mean(0), axis=0)).sum(axis=1)
    freq = np.fft.rfftfreq(len(g), 0.01)
    # Energy above twice the band is only leakage (< 1 %).
    assert (spec[freq > 4.0] ** 2).sum() < 0.01 * (spec**2).sum()
    again = sim.random_motion(60.0, 100.0, seed=11, peak_rate=2.5, peak_acc=4.0, bandwidth=2.0)
    np.testing.assert_array_equal(again.quat, m.quat)
    assert not np.array_equal(sim.random_motion(60.0, 100.0, seed=12).quat, m.quat)


def test_generic_entry_uses_finite_differences_exact_on_cubics():
    t = np.arange(200) / 100.0
    pos = np.stack([t**3, 2 * t**2, np.zeros_like(t)], axis=1)
    q = np.tile([1.0, 0, 0, 0], (200, 1)).astype(np.float32)
    rec = sim.from_motion(q, pos.tolist(), 100.0, IDEAL())
    np.testing.assert_allclose(
        rec.acc, np.stack([6 * t, np.full_like(t, 4.0), np.full_like(t, 9.81)], 1), atol=1e-8
    )
    assert rec.rate == 100.0 and rec.quat is not None and rec.quat.dtype == np.float64


def _noise_only(**kw) -> sim.ImuErrors:
    e = IDEAL()
    for k, v in kw.items():
        sensor, attr = k.split("__")
        setattr(getattr(e, sensor), attr, v)
    return e


def test_noise_density_gives_sigma_and_seed_eq2_arw():
    rate, nd = 100.0, 0.01 * sim.DPS
    rec = sim.simulate(sim.stationary(10_000.0, rate), _noise_only(gyr__noise_density=nd), seed=4)
    n = len(rec)
    sigma = nd * np.sqrt(rate)
    # Sample std has relative standard error 1/√(2n); allow 5.
    assert rec.gyr.std(axis=0) == pytest.approx(np.full(3, sigma), rel=5 / np.sqrt(2 * n))
    # Seed eq. 2: ARW = σ·√δt, the std of the angle integrated over 1 s is ARW·√1 s.
    arw = sigma * np.sqrt(1 / rate)
    assert arw == pytest.approx(nd)
    seg = 1000  # 10 s segments
    angles = (rec.gyr[: n // seg * seg].reshape(-1, seg, 3).sum(axis=1) / rate).ravel()
    assert angles.std() == pytest.approx(arw * np.sqrt(seg / rate), rel=5 / np.sqrt(2 * len(angles)))


def test_saturation_clips_exactly_at_the_range():
    m = sim.random_motion(20.0, 100.0, seed=2, peak_acc=80.0, bandwidth=3.0)
    r = 5 * sim.G
    rec = sim.simulate(m, _noise_only(acc__range=r), seed=0)
    ideal = rec.meta["ideal"].acc
    clipped = np.abs(ideal) >= r
    assert clipped.any() and (~clipped).any()
    np.testing.assert_array_equal(rec.acc[clipped], np.sign(ideal[clipped]) * r)
    np.testing.assert_array_equal(rec.acc[~clipped], ideal[~clipped])


def test_quantisation_steps():
    res = 4000 * sim.DPS / 65536
    m = sim.random_motion(10.0, 100.0, seed=5)
    rec = sim.simulate(m, _noise_only(gyr__resolution=res), seed=0)
    k = rec.gyr / res
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert np.abs(rec.gyr - rec.meta["ideal"].gyr).max() <= res / 2 * (1 + 1e-12)


def test_gain_bias_and_iron_are_applied_as_documented():
    e = IDEAL()
    e.gyr.bias = (0.01, -0.02, 0.03)
    e.gyr.bias_sd, e.gyr.scale_sd, e.gyr.misalignment_sd = 0.005, 0.01, 0.002
    e.gyr.scale = (0.02, 0.0, 0.0)
    e.hard_iron = (5.0, -3.0, 1.0)
    e.soft_iron = [[1.1, 0.05, 0.0], [0.05, 0.9, 0.02], [0.0, 0.02, 1.0]]
    rec = sim.simulate(sim.random_motion(5.0, 100.0, seed=1), e, seed=9)
    t = rec.meta["errors"]
    ide = rec.meta["ideal"]
    m = t["gyr"]["matrix"]
    np.testing.assert_allclose(m, np.eye(3) + np.diag(t["gyr"]["scale"]) + t["gyr"]["misalignment"])
    np.testing.assert_array_equal(np.diag(t["gyr"]["misalignment"]), 0.0)
    assert t["gyr"]["scale"][0] != 0.02 and t["gyr"]["bias"][0] != 0.01  # drawn parts added
    np.testing.assert_allclose(rec.gyr, ide.gyr @ m.T + t["gyr"]["bias"], atol=1e-13)
    np.testing.assert_allclose(rec.mag, ide.mag @ np.asarray(e.soft_iron).T + e.hard_iron, atol=1e-12)
    assert t["gyr"]["drift"] is None


def test_bandwidth_is_the_documented_first_order_filter():
    rate, fc = 100.0, 10.0
    rec = sim.simulate(sim.random_motion(5.0, rate, seed=6, bandwidth=5.0), _noise_only(gyr__bandwidth=fc))
    x = rec.meta["ideal"].gyr
    a = 1 - np.exp(-2 * np.pi * fc / rate)
    ref, _ = lfilter([a], [1, a - 1], x, axis=0, zi=np.tile((1 - a) * x[0], (1, 1)))
    np.testing.assert_allclose(rec.gyr, ref, atol=1e-12)


def test_gauss_markov_and_random_walk_statistics():
    rate = 10.0
    sig, tau, k = 1e-3, 2.0, 2e-4
    rec = sim.simulate(
        sim.stationary(20_000.0, rate), _noise_only(gyr__bias_instability=sig, gyr__bias_tau=tau)
    )
    d = rec.meta["errors"]["gyr"]["drift"]
    # About T/(2τ) = 5000 independent values per axis, 15000 in all: variance within 5·√(2/15000).
    assert d.var() == pytest.approx(sig**2, rel=5 * np.sqrt(2 / 15000))
    lag = int(tau * rate)
    rho = np.mean(d[lag:] * d[:-lag]) / d.var()
    assert rho == pytest.approx(np.exp(-1), abs=0.05)
    np.testing.assert_allclose(rec.gyr, d, atol=0)
    rec = sim.simulate(sim.stationary(2000.0, rate), _noise_only(gyr__random_walk=k))
    inc = np.diff(rec.meta["errors"]["gyr"]["drift"], axis=0)
    assert inc.std() == pytest.approx(k * np.sqrt(1 / rate), rel=5 / np.sqrt(2 * inc.size))


def test_disturbance_drops_and_jitter():
    e = IDEAL()
    e.disturbances = [sim.Disturbance(1.0, 2.0, (0.0, 30.0, 0.0))]
    e.drop_probability = 0.05
    e.jitter = 1e-3
    m = sim.random_motion(100.0, 100.0, seed=8)
    rec = sim.simulate(m, e, seed=3)
    t = rec.meta["errors"]
    inside = (t["time"] >= 1.0) & (t["time"] < 2.0)
    ok = ~t["dropped"]
    extra = _rot(m.quat).inv().apply([0.0, 30.0, 0.0])
    ide = rec.meta["ideal"]
    np.testing.assert_allclose(rec.mag[inside & ok], (ide.mag + extra)[inside & ok], atol=1e-12)
    np.testing.assert_allclose(rec.mag[~inside & ok], ide.mag[~inside & ok], atol=1e-12)
    n = len(rec)
    # Binomial: 5 standard deviations.
    assert abs(t["dropped"].mean() - 0.05) < 5 * np.sqrt(0.05 * 0.95 / n)
    for x in (rec.gyr, rec.acc, rec.mag):
        np.testing.assert_array_equal(np.isnan(x).all(axis=1), t["dropped"])
        assert not np.isnan(x[ok]).any()
    assert rec.rate is None and rec.timestamps is not None
    dev = rec.timestamps - t["time"]
    assert np.all(np.diff(rec.timestamps) > 0) and np.abs(dev).max() <= 0.45 / 100
    # Truncation at 4.5σ changes the std by < 1e-4; sampling error 1/√(2n).
    assert dev.std() == pytest.approx(1e-3, rel=5 / np.sqrt(2 * n))


def test_deterministic_per_seed_and_terms_keep_their_draws():
    m = sim.random_motion(5.0, seed=0)
    a = sim.simulate(m, seed=42)
    b = sim.simulate(m, seed=42)
    np.testing.assert_array_equal(a.gyr, b.gyr)
    np.testing.assert_array_equal(a.mag, b.mag)
    c = sim.simulate(m, seed=43)
    assert not np.array_equal(a.gyr, c.gyr)
    e = sim.ImuErrors()
    e.gyr.noise_density = 0.0
    d = sim.simulate(m, e, seed=42)
    np.testing.assert_array_equal(d.meta["errors"]["gyr"]["bias"], a.meta["errors"]["gyr"]["bias"])
    np.testing.assert_array_equal(d.acc, a.acc)


def test_mems_defaults_are_plausible_and_documented_units():
    e = sim.ImuErrors()
    assert e.gyr.noise_density == pytest.approx(0.01 * np.pi / 180)
    assert e.acc.noise_density == pytest.approx(150e-6 * 9.80665)
    assert e.acc.range >= 5 * sim.G  # seed §II.1
    rec = sim.simulate(sim.seed_fig8(10.0), seed=0)
    assert np.isfinite(rec.gyr).all() and rec.meta["frame"] == "ENU"
    assert rec.meta["errors"]["gyr"]["drift"].shape == (1000, 3)


def test_bad_input_names_the_argument():
    m = sim.stationary(1.0)
    with pytest.raises(ValueError, match="frame"):
        sim.simulate(m, frame="XYZ")
    with pytest.raises(errors.ShapeError, match="quat"):
        sim.from_motion(np.ones((10, 3)), np.zeros(3), 100.0)
    q = np.tile([1.0, 0, 0, 0], (10, 1))
    q[4] = 0
    with pytest.raises(errors.ZeroNormError, match="quat"):
        sim.from_motion(q, np.zeros(3), 100.0)
    q[4] = np.nan
    with pytest.raises(errors.NonFiniteError, match="quat"):
        sim.from_motion(q, np.zeros(3), 100.0)
    e = IDEAL()
    e.gyr.noise_density = -1.0
    with pytest.raises(errors.ImuflowError, match=r"errors\.gyr"):
        sim.simulate(m, e)
    with pytest.raises(ValueError, match="seed"):
        sim.simulate(m, seed=-1)
    with pytest.raises(errors.ImuflowError, match="rate"):
        sim.stationary(1.0, rate=0.0)
    with pytest.raises(errors.ImuflowError, match="bandwidth"):
        sim.random_motion(1.0, 10.0, bandwidth=6.0)
    with pytest.raises(errors.ShapeError, match="misalignment"):
        e = IDEAL()
        e.acc.misalignment = np.zeros(4)
        sim.simulate(m, e)


def test_module_doctests_run():
    import doctest

    assert doctest.testmod(sim).failed == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32), peak=st.floats(0.1, 20.0), rate=st.sampled_from([50.0, 100.0, 400.0]))
def test_any_random_motion_integrates_back(seed, peak, rate):
    m = sim.random_motion(2.0, rate, seed=seed, peak_rate=peak, bandwidth=min(5.0, rate / 4))
    back = _core.sim_integrate(m.quat[0], sim.ideal(m).gyr, m.rate)
    rel = _rot(back).inv() * _rot(m.quat)
    assert np.abs(rel.as_rotvec()).max() < 1e-9


def test_threads_do_not_change_the_draws():
    import imuflow

    m = sim.random_motion(1000.0, seed=2)  # 10⁵ samples: above the threading threshold
    try:
        imuflow.set_num_threads(1)
        a = sim.simulate(m, seed=1)
        imuflow.set_num_threads(2)
        b = sim.simulate(m, seed=1)
    finally:
        imuflow.set_num_threads(0)
    for x, y in ((a.gyr, b.gyr), (a.acc, b.acc), (a.mag, b.mag)):
        np.testing.assert_array_equal(x, y)


def test_concatenated_motions_keep_body_rates_and_continue():
    parts = [sim.stationary(1.0), sim.random_motion(3.0, seed=1), sim.seed_fig8(5.0, rest=1.0)]
    m = sim.concatenate(*parts)
    assert len(m) == sum(len(p) for p in parts)
    g = sim.ideal(m).gyr
    np.testing.assert_allclose(g, np.vstack([sim.ideal(p).gyr for p in parts]), atol=1e-9)
    back = _core.sim_integrate(m.quat[0], g, m.rate)
    assert np.abs((_rot(back).inv() * _rot(m.quat)).as_rotvec()).max() < 1e-9
    # Positions continue (one sample apart) and accelerations keep their norms.
    j = len(parts[0]) + len(parts[1])
    np.testing.assert_allclose(m.pos[j], m.pos[j - 1], atol=1e-12)
    np.testing.assert_allclose(
        np.linalg.norm(m.acc[len(parts[0]) : j], axis=1), np.linalg.norm(parts[1].acc, axis=1), atol=1e-12
    )
    with pytest.raises(ValueError, match="rate"):
        sim.concatenate(sim.stationary(1.0, 100.0), sim.stationary(1.0, 50.0))


@settings(max_examples=20, deadline=None)
@given(
    bias=st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),
    scale=st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),
    mis=st.floats(0.0, 0.01),
    seed=st.integers(0, 2**63),
)
def test_gain_and_bias_identity_holds_for_any_setting(bias, scale, mis, seed):
    e = IDEAL()
    e.acc.bias, e.acc.scale, e.acc.misalignment_sd = bias, scale, mis
    rec = sim.simulate(sim.random_motion(1.0, seed=3), e, seed=seed, frame="NED")
    t = rec.meta["errors"]["acc"]
    np.testing.assert_allclose(rec.acc, rec.meta["ideal"].acc @ t["matrix"].T + t["bias"], atol=1e-12)
    np.testing.assert_allclose(t["bias"], bias, atol=0)  # no drawn part: bias_sd = 0
