"""Dryden turbulence statistics over a long seeded run, and determinism."""

import math

import numpy as np
import pytest

from sim.wind import WindConfig, WindField

SIG = (1.2, 0.9, 0.6)
LEN = (20.0, 20.0, 10.0)
V = 10.0  # time scales L/V = 2, 2, 1 s


@pytest.fixture(scope="module")
def series():
    w = WindConfig(turbulence_sigma_uvw_mps=SIG, turbulence_length_uvw_m=LEN, turbulence_speed_mps=V, seed=11)
    return WindField(w).series(150_000)  # 1500 s: 750-1500 correlation times per component


def autocorr(x, lag):
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_variance(series):
    # calm steady wind: u is along north, v east, w down; sigma within 8 % (sampling error ~3-4 %)
    for i in range(3):
        assert series[:, i].std() == pytest.approx(SIG[i], rel=0.08)
        assert abs(series[:, i].mean()) < 0.15 * SIG[i]


def test_correlation_length(series):
    dt = 0.01
    # longitudinal: rho(x) = exp(-x/L); integral length = L
    lag = round(LEN[0] / V / dt)
    assert autocorr(series[:, 0], lag) == pytest.approx(math.exp(-1.0), abs=0.05)
    x = series[:, 0] - series[:, 0].mean()
    r = np.array([autocorr(x, k) for k in range(1, round(5 * LEN[0] / V / dt), 10)])
    integral_m = V * (0.5 * dt + np.sum(r) * dt * 10)
    assert integral_m == pytest.approx(LEN[0], rel=0.2)
    # lateral/vertical: rho(x) = (1 - x/2L) exp(-x/L): 0.184 at x = L, zero crossing at x = 2L
    for i in (1, 2):
        lag = round(LEN[i] / V / dt)
        assert autocorr(series[:, i], lag) == pytest.approx(0.5 * math.exp(-1.0), abs=0.06)
        assert abs(autocorr(series[:, i], 2 * lag)) < 0.06


def test_seeded_and_access_pattern_independent():
    w = WindConfig(turbulence_sigma_uvw_mps=(1.0, 1.0, 0.5), seed=5)
    a = WindField(w).series(3000)
    f = WindField(w)
    b = np.array([f.wind_ned_mps(k) for k in range(0, 3000)])
    assert np.array_equal(a, b)
    f2 = WindField(w)
    assert np.array_equal(f2.wind_ned_mps(2999), a[2999])  # jumping ahead gives the same sample
    c = WindField(WindConfig(turbulence_sigma_uvw_mps=(1.0, 1.0, 0.5), seed=6)).series(3000)
    assert not np.array_equal(a, c)


def test_turbulence_rotates_with_the_mean_wind():
    w = WindConfig(
        steady_ned_mps=(0.0, 6.0, 0.0),
        turbulence_sigma_uvw_mps=(1.0, 0.01, 0.01),
        turbulence_length_uvw_m=(10.0, 10.0, 10.0),
        turbulence_speed_mps=6.0,
        seed=2,
    )
    s = WindField(w).series(60000)  # 600 s, 360 time scales: the mean is within 0.08 m/s (1 sigma)
    assert s[:, 1].std() > 20 * s[:, 0].std()  # u (along the wind) is east here
    assert s[:, 1].mean() == pytest.approx(6.0, abs=0.3)
