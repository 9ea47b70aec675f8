"""The Allan fit weighted by the model (issue 17): the rate random walk is no longer biased low,
and the confidence intervals match allantools'."""

from __future__ import annotations

import numpy as np
import pytest

from imuflow import sensors
from imuflow.errors import ImuflowError

allantools = pytest.importorskip("allantools")


def _record(seed: int, n: int, rate: float, arw: float, rrw: float) -> np.ndarray:
    """White rate noise of density ``arw`` plus a random walk of the rate with ``rrw``."""
    rng = np.random.default_rng(seed)
    white = rng.normal(0, arw * np.sqrt(rate), n)
    walk = np.cumsum(rng.normal(0, rrw / np.sqrt(rate), n))
    return white + walk


def test_rate_random_walk_is_unbiased_over_simulated_records() -> None:
    # 18 records as in the issue (where the old fit gave a mean ratio of 0.78).
    k_true, n_true = 1e-4, 1e-3
    ratios, arw = [], []
    for seed in range(18):
        x = _record(seed, 200_000, 100.0, n_true, k_true)
        fit = sensors.allan_deviation(x, 100.0).noise()
        ratios.append(fit.rate_random_walk[0] / k_true)
        arw.append(fit.random_walk[0] / n_true)
    mean = float(np.mean(ratios))
    # The spread of one record's K is ~25 % (few long averaging times), so the mean of 18 has a
    # standard error of ~6 %: a bound of 12 % (two standard errors) around 1.
    assert abs(mean - 1) < 0.12, f"mean K ratio {mean:.3f} ({np.round(ratios, 2)})"
    assert abs(np.mean(arw) - 1) < 0.02


def test_edf_and_confidence_intervals_match_allantools() -> None:
    x = _record(1, 20_000, 10.0, 1e-3, 0.0)
    a = sensors.allan_deviation(x, 10.0, taus="octave")
    fit = a.noise()
    n = a.samples
    m = np.round(a.tau * a.rate).astype(int)
    # White rate noise dominates everywhere: allantools' white-FM edf (alpha = 0), N + 1 phase points.
    want = [max(allantools.edf_simple(n + 1, mi, 0), 1.0) for mi in m]
    np.testing.assert_allclose(fit.edf[:, 0], want, rtol=1e-12)
    lo, hi = a.confidence_interval()
    for i, _mi in enumerate(m):
        wl, wh = allantools.confidence_interval(a.adev[i, 0], want[i])
        assert abs(lo[i, 0] - wl) < 1e-9 * wl and abs(hi[i, 0] - wh) < 1e-9 * wh
    assert np.all(lo <= a.adev) and np.all(a.adev <= hi)
    assert fit.std is not None and fit.std.shape == (3, 1)


def test_confidence_interval_arguments() -> None:
    a = sensors.allan_deviation(np.random.default_rng(0).normal(size=1000), 1.0)
    with pytest.raises(ImuflowError, match="`ci`"):
        a.confidence_interval(ci=1.5)
    with pytest.raises(ImuflowError, match="`edf`"):
        a.confidence_interval(edf=-1.0)
