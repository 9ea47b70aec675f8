"""Tests of imuflow.sensors: Allan deviation against allantools and the theory of each noise
term, static calibration on simulated data with known errors, and the selection check."""

from __future__ import annotations

import numpy as np
import pytest

from imuflow import errors, sensors
from imuflow import simulate as sim


def _only(**kw: float) -> sim.ImuErrors:
    e = sim.ImuErrors.ideal()
    for k, v in kw.items():
        setattr(e.gyr, k, v)
    return e


def test_matches_allantools_oadev():
    allantools = pytest.importorskip("allantools")
    rng = np.random.default_rng(0)
    y = rng.normal(0.0, 0.01, 20_000) + np.cumsum(rng.normal(0.0, 1e-4, 20_000))
    ours = sensors.allan_deviation(y, 50.0, taus="octave")
    t, dev, _, n = allantools.oadev(y, rate=50.0, data_type="freq", taus=ours.tau)
    np.testing.assert_allclose(t, ours.tau)
    np.testing.assert_allclose(ours.adev[:, 0], dev, rtol=1e-9)
    np.testing.assert_array_equal(ours.terms, n)


def test_white_noise_density_in_gives_random_walk_out():
    nd = 0.01 * sim.DPS
    rec = sim.simulate(sim.stationary(10_000.0, 100.0), _only(noise_density=nd), seed=1)
    a = sensors.allan_deviation(rec)
    # Theory: σ(τ) = N/√τ. Overlapping ADEV of white FM has edf ≈ 3(n/m − 1)/2 ... ≥ 100 for
    # m ≤ n/100: relative std 1/√(2 edf) < 7 %; allow 5 of those at the short end (m ≤ n/1000).
    short = a.tau * a.rate <= len(rec) / 1000
    edf = 1.5 * (len(rec) / (a.tau[short] * a.rate) - 1)
    rel = np.abs(a.adev[short] * np.sqrt(a.tau[short, None]) / nd - 1)
    assert np.all(rel < 5 / np.sqrt(2 * edf)[:, None])
    n = a.noise()
    # The fit pools ~10⁶ samples: its relative error is ~1e-3; 1 % is ten of those.
    np.testing.assert_allclose(n.random_walk, nd, rtol=0.01)


def test_rate_random_walk_is_recovered():
    nd, k = 1e-3, 1e-5
    rec = sim.simulate(sim.stationary(1e5, 10.0), _only(noise_density=nd, random_walk=k), seed=3)
    n = sensors.allan_deviation(rec).noise()
    np.testing.assert_allclose(n.random_walk, nd, rtol=0.01)
    # K rests on the longest τ, a few degrees of freedom each: a channel's K scatters by ≈10 %
    # (1/√(2·edf) with edf ≈ 50 over the last decade), the mean of three by ≈6 %; allow 4 of those.
    assert n.rate_random_walk.mean() == pytest.approx(k, rel=0.25)


def test_flicker_noise_gives_the_bias_instability():
    # Flicker (1/f) noise of two-sided PSD B²/(2πf) (IEEE 952's convention; one-sided B²/(πf))
    # shaped in the frequency domain; its Allan deviation is flat at B·√(2 ln2/π) (IEEE 952,
    # Annex C). Unit white noise has one-sided PSD 2/fs, so the gain is √(S₁(f)·fs/2).
    rng = np.random.default_rng(5)
    n, fs, b = 2**20, 100.0, 1e-3
    f = np.fft.rfftfreq(n, 1 / fs)
    h = np.zeros_like(f)
    h[1:] = np.sqrt(b**2 / (np.pi * f[1:]) * fs / 2)
    y = np.fft.irfft(np.fft.rfft(rng.normal(size=(n, 3)), axis=0) * h[:, None], n=n, axis=0)
    a = sensors.allan_deviation(y, fs)
    # The flat part is free of the ends (τ ≥ 0.1 s); at τ ≤ 10 s of a 10⁴ s record there are
    # ≥ 1000 averages: relative std ≤ 1/√2000 ≈ 2.2 %, so 10 % is 4.5 of them.
    mid = (a.tau >= 0.1) & (a.tau <= 10)
    np.testing.assert_allclose(a.adev[mid], b * np.sqrt(2 * np.log(2) / np.pi), rtol=0.1)
    np.testing.assert_allclose(a.noise().bias_instability, b, rtol=0.1)
    # The read-out takes the minimum over τ with ≥ 20 averages, where each point scatters by up
    # to 1/√(2·20) ≈ 16 %; the minimum of such points sits about one of those low. Allow 20 %.
    np.testing.assert_allclose(a.bias_instability(), b, rtol=0.2)


def test_gauss_markov_follows_its_closed_form():
    q, tc, fs = 1e-3, 10.0, 10.0
    rec = sim.simulate(sim.stationary(2e5, fs), _only(bias_instability=q, bias_tau=tc), seed=2)
    a = sensors.allan_deviation(rec, taus=np.array([1.0, 3.0, 10.0, 30.0, 100.0]))
    t = a.tau
    # σ²(τ) = (2q²T/τ)·[1 − T/(2τ)·(3 − 4e^{−τ/T} + e^{−2τ/T})] (first-order Gauss–Markov).
    var = 2 * q**2 * tc / t * (1 - tc / (2 * t) * (3 - 4 * np.exp(-t / tc) + np.exp(-2 * t / tc)))
    # About 2e5 s / max(τ, T) ≥ 2000 independent averages: relative std ≤ 2 %; allow 10 %.
    np.testing.assert_allclose(a.adev, np.sqrt(var)[:, None] * np.ones(3), rtol=0.1)
    # Read the datasheet way, its peak 0.617 q (τ ≈ 1.89 T) gives B ≈ 0.93 q: checked on the
    # closed form, since a curve of 5 points is only an upper bound of the minimum.
    x = np.linspace(0.05, 20, 4000)
    peak = np.sqrt((2 / x * (1 - 1 / (2 * x) * (3 - 4 * np.exp(-x) + np.exp(-2 * x)))).max())
    assert peak == pytest.approx(0.617, abs=1e-3)


def test_allan_input_checks():
    with pytest.raises(errors.ImuflowError, match="NaN"):
        sensors.allan_deviation([1.0, np.nan, 2.0, 3.0, 4.0], 1.0)
    with pytest.raises(errors.NonFiniteError):
        sensors.allan_deviation([1.0, np.inf, 2.0, 3.0, 4.0], 1.0)
    with pytest.raises(ValueError, match="taus"):
        sensors.allan_deviation(np.zeros(10), 1.0, taus="weekly")
    with pytest.raises(errors.ImuflowError, match="taus"):
        sensors.allan_deviation(np.zeros(10), 1.0, taus=[100.0])


def test_gyro_bias_recovers_the_bias_and_refuses_motion():
    rec = sim.simulate(sim.stationary(30.0), seed=7)
    cal = sensors.gyro_bias(rec)
    truth = rec.meta["errors"]["gyr"]["bias"] + rec.meta["errors"]["gyr"]["drift"].mean(axis=0)
    # White noise averages to σ/√n; the 16-bit quantisation (1.07e-3 rad/s LSB) adds at most
    # LSB/2 of bias when σ < LSB (here σ = 1.7e-3 rad/s dithers it). Allow 5σ/√n + LSB/10.
    sigma = 0.01 * sim.DPS * 10.0
    tol = 5 * sigma / np.sqrt(len(rec)) + 4000 * sim.DPS / 65536 / 10
    np.testing.assert_allclose(cal.bias, truth, atol=tol)
    fixed = cal.apply(rec)
    assert abs(np.nanmean(fixed.gyr, axis=0)).max() < tol
    np.testing.assert_allclose(cal.apply(rec.gyr), fixed.gyr)
    moving = sim.simulate(sim.seed_fig8(20.0), seed=7)
    with pytest.raises(errors.ImuflowError, match="not at rest"):
        sensors.gyro_bias(moving)


def test_six_position_accelerometer_calibration():
    e = sim.ImuErrors()
    e.acc.bias_instability = 0.0
    e.acc.misalignment_sd = 0.0  # the diagonal model has no cross-axis terms
    faces = [np.array(v, dtype=float) for v in np.vstack([np.eye(3), -np.eye(3)])]
    windows = []
    for k, up in enumerate(faces):
        # The orientation that turns the sensor's `up` axis to global +z.
        axis = np.cross(up, [0, 0, 1.0])
        s, c = np.linalg.norm(axis), up[2]
        if s < 1e-12:
            q = [1.0, 0, 0, 0] if c > 0 else [0.0, 1.0, 0, 0]
        else:
            ang = np.arctan2(s, c)
            q = [np.cos(ang / 2), *(np.sin(ang / 2) * axis / s)]
        windows.append(sim.simulate(sim.stationary(20.0, quat=q), e, seed=11).acc)
        assert k < 6
    cal = sensors.accelerometer_calibration(windows, gravity=9.81)
    t = sim.simulate(sim.stationary(1.0), e, seed=11).meta["errors"]["acc"]
    # Each mean has noise 150 µg·√100/√2000 ≈ 3.3e-4 m/s² and the ±8 g LSB is 2.4e-3 m/s²
    # (dithered by noise of similar size); bias and scale errors of a few 1e-4 follow.
    np.testing.assert_allclose(cal.bias, t["bias"], atol=2e-3)
    np.testing.assert_allclose(cal.scale, t["scale"], atol=2e-4)
    np.testing.assert_allclose(np.linalg.norm(cal.apply(windows[0]).mean(0)), 9.81, atol=2e-3)
    with pytest.raises(errors.ImuflowError, match="6 static positions"):
        sensors.accelerometer_calibration(windows[:3])


def test_ellipsoid_fit_recovers_hard_and_soft_iron():
    s = np.array([[1.2, 0.1, -0.05], [0.1, 0.9, 0.08], [-0.05, 0.08, 1.05]])
    h = np.array([12.0, -7.0, 20.0])
    e = sim.ImuErrors.ideal()
    e.hard_iron, e.soft_iron = h, s
    e.mag.noise_density = 0.03  # σ = 0.095 µT per sample at 10 Hz
    # Orientations spread uniformly (the fit needs every direction; the gyro is irrelevant here).
    q = np.random.default_rng(0).normal(size=(5000, 4))
    rec = sim.from_motion(q, np.zeros(3), 10.0, e, seed=1)
    cal = sensors.magnetometer_calibration(rec, strength=50.0)
    # Least squares over n = 5000 points: the centre errs by ≈ σ·√(3/n) ≈ 2.3e-3 µT and the
    # correction by ≈ (σ/50 µT)·√(6/n) ≈ 7e-5; allow about 5 of each.
    np.testing.assert_allclose(cal.hard_iron, h, atol=0.015)
    np.testing.assert_allclose(cal.soft_iron, np.linalg.inv(s), atol=5e-4)
    fixed = cal.apply(rec)
    np.testing.assert_allclose(np.linalg.norm(fixed.mag, axis=1), 50.0, atol=6 * 0.095)
    assert cal.rms < 0.12
    with pytest.raises(errors.ImuflowError, match="ellipsoid"):
        flat = rec.mag.copy()
        flat[:, 2] = 0.0
        sensors.magnetometer_calibration(flat)


def test_check_sensor_applies_the_seed_criteria():
    good = sensors.Datasheet(
        acc_range=8 * 9.81,
        acc_bandwidth=60.0,
        gyr_range=np.radians(2000),
        gyr_bandwidth=60.0,
        gyr_noise_density=np.radians(0.01),
        gyr_bias_stability=np.radians(10 / 3600),
    )
    r = sensors.check_sensor(good, session=3600.0)
    assert r.suitable
    assert r.drift_random_walk == pytest.approx(np.radians(0.01) * 60.0)
    assert r.drift_bias_instability == pytest.approx(np.radians(10.0))
    coarse = sensors.Datasheet(
        gyr_noise_density=np.radians(0.01), gyr_bandwidth=40.0, gyr_resolution=np.radians(1.0)
    )
    assert any("quantisation" in n for n in sensors.check_sensor(coarse).notes)
    bad = sensors.Datasheet(acc_range=2 * 9.81, acc_bandwidth=20.0)
    r = sensors.check_sensor(bad)
    assert not r.suitable
    failed = {c.name for c in r.checks if c.ok is False}
    assert failed == {"acc_range", "acc_bandwidth"}
    assert {c.name for c in r.checks if c.ok is None} == {"gyr_range", "gyr_bandwidth"}


def test_module_doctests_run():
    import doctest

    assert doctest.testmod(sensors).failed == 0


def test_plot_is_ready_and_nan_rows_are_left_out_of_the_bias():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = sim.ImuErrors()
    e.drop_probability = 0.1
    rec = sim.simulate(sim.stationary(20.0), e, seed=3)
    assert np.isnan(rec.gyr).any()
    cal = sensors.gyro_bias(rec)
    assert cal.samples == int((~rec.meta["errors"]["dropped"]).sum())
    assert np.isfinite(cal.bias).all()
    still = sim.simulate(sim.stationary(200.0), sim.ImuErrors(), seed=3)
    fig, ax = plt.subplots()
    out = sensors.allan_deviation(still).plot(ax)
    assert out is ax and len(ax.get_lines()) == 6  # three channels and their fits
    plt.close(fig)


def test_full_mems_gyro_noise_density_in_gives_arw_out():
    # The whole MEMS chain: the 16-bit LSB q adds white noise of variance q²/12 per sample
    # (σ = 1.7e-3 rad/s > q = 1.07e-3 rad/s dithers it), i.e. a density q/√(12·rate).
    rate = 100.0
    rec = sim.simulate(sim.stationary(3000.0, rate), seed=8)
    e = sim.ImuErrors().gyr
    expected = np.sqrt(e.noise_density**2 + e.resolution**2 / (12 * rate))
    n = sensors.allan_deviation(rec).noise()
    # 3·10⁵ samples pin N to ~0.3 %; the drift terms hardly touch the short τ. Allow 3 %.
    np.testing.assert_allclose(n.random_walk, expected, rtol=0.03)
    assert not np.allclose(n.random_walk, e.noise_density, rtol=0.005)  # quantisation is seen
