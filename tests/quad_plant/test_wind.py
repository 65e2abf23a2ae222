"""Tests of the Dryden gust generator (quad_plant.wind), following dryden.md.

Statistical tests compare estimates against the MIL-F-8785C theory (written out below,
independently of the module) with a tolerance of 4 standard errors of the estimator,
computed from the theoretical autocorrelation (Isserlis/Bartlett formulas for a zero-mean
Gaussian process) or, for Welch band averages, from the scatter over independent blocks.
A correct generator fails a single check with probability about 6e-5 (4e-4 for the Welch
bands, whose SE is estimated); the seeds are fixed and were not chosen to pass.

Case: light turbulence, W20 = 15 kt, h = 10 m, advected at V = W20 (project defaults).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, signal

from quad_plant.wind import (FT, KT, DrydenGust, DrydenParams, _zoh_dryden_lateral,
                             _zoh_first_order, low_altitude_turbulence)

W20_MPS = 15 * KT
ALTITUDE_M = 10.0
AIRSPEED_MPS = W20_MPS
N_SE = 4.0                      # tolerance in standard errors
CHUNK = 2 ** 17                 # vectorised generation in chunks (bounded memory)
AXES = ('u', 'v', 'w')


def light_params() -> DrydenParams:
    return low_altitude_turbulence(ALTITUDE_M, W20_MPS)


def make_gust(dt: float, seed: int, azimuth_rad: float = 0.0,
              params: DrydenParams | None = None) -> DrydenGust:
    return DrydenGust(params or light_params(), AIRSPEED_MPS, dt,
                      np.random.default_rng(seed), azimuth_rad=azimuth_rad)


def to_uvw(gust: DrydenGust, enu: np.ndarray) -> np.ndarray:
    """ENU samples (n, 3) back to (u, v, w) with the generator's (orthonormal) rotation."""
    return enu @ gust.rotation


# Theory written here from the MIL-F-8785C formulas (dryden.md), independently of the
# generator's own autocorrelation/psd methods, so a wrong L/V in the module cannot cancel.
def theory_time_constant(axis: str, params: DrydenParams | None = None,
                         airspeed: float = AIRSPEED_MPS) -> float:
    p = params or light_params()
    return {'u': p.L_u, 'v': p.L_v, 'w': p.L_w}[axis] / airspeed


def theory_autocorrelation(axis: str, tau, params: DrydenParams | None = None,
                           airspeed: float = AIRSPEED_MPS) -> np.ndarray:
    """R_u = sigma_u^2 exp(-V|tau|/L_u); R_v = sigma_v^2 exp(-V|tau|/L_v)(1 - V|tau|/(2 L_v))."""
    p = params or light_params()
    sigma = {'u': p.sigma_u, 'v': p.sigma_v, 'w': p.sigma_w}[axis]
    r = np.abs(np.asarray(tau, dtype=float)) / theory_time_constant(axis, p, airspeed)
    shape = np.exp(-r) if axis == 'u' else np.exp(-r) * (1 - r / 2)
    return sigma ** 2 * shape


def theory_psd(axis: str, f_hz, params: DrydenParams | None = None,
               airspeed: float = AIRSPEED_MPS) -> np.ndarray:
    """One-sided PSD per Hz: the spatial spectrum Phi(Omega) times dOmega/df = 2 pi / V."""
    p = params or light_params()
    L = {'u': p.L_u, 'v': p.L_v, 'w': p.L_w}[axis]
    sigma = {'u': p.sigma_u, 'v': p.sigma_v, 'w': p.sigma_w}[axis]
    x2 = (L * 2 * np.pi * np.asarray(f_hz, dtype=float) / airspeed) ** 2
    if axis == 'u':
        phi = sigma ** 2 * (2 * L / np.pi) / (1 + x2)
    else:
        phi = sigma ** 2 * (L / np.pi) * (1 + 3 * x2) / (1 + x2) ** 2
    return phi * 2 * np.pi / airspeed


def mean_square_standard_error(axis: str, dt: float, n: int) -> float:
    """Standard deviation of mean(x_i^2), i < n, for a zero-mean Gaussian sequence.

    Isserlis: Var(mean x^2) = (2 / n) sum_{|k| < n} (1 - |k| / n) R(k dt)^2, exact for a
    stationary Gaussian sequence; R is the theoretical autocorrelation (R^2 has decayed
    below 1e-30 by 40 time constants, so the sum is truncated there).
    """
    extent = min(n - 1, math.ceil(40 * theory_time_constant(axis) / dt))
    lags = np.arange(-extent, extent + 1)
    r = theory_autocorrelation(axis, lags * dt)
    return math.sqrt(2.0 / n * np.sum((1.0 - np.abs(lags) / n) * r ** 2))


# ---------------------------------------------------------------------------------------
# Parameters and theory
# ---------------------------------------------------------------------------------------
def test_check_value_100ft_and_unit_conversion():
    p = low_altitude_turbulence(100 * FT, W20_MPS)
    assert p.L_u / FT == pytest.approx(505.169, abs=5e-4)
    assert p.L_v == p.L_u
    assert p.L_w / FT == pytest.approx(100.0, rel=1e-12)
    assert p.sigma_u / p.sigma_w == pytest.approx(1.715849, abs=5e-7)
    assert p.sigma_v == p.sigma_u
    assert p.sigma_w == pytest.approx(0.1 * 15 * 0.514444, rel=1e-12)   # 1.5 kt in m/s


def test_altitude_floor_and_ceiling():
    at_floor = low_altitude_turbulence(10 * FT, W20_MPS)
    assert low_altitude_turbulence(0.0, W20_MPS) == at_floor
    assert low_altitude_turbulence(1.0, W20_MPS) == at_floor          # 1 m = 3.3 ft < 10 ft
    assert at_floor.L_w == pytest.approx(10 * FT)
    assert low_altitude_turbulence(1000 * FT, W20_MPS).L_u == pytest.approx(1000 * FT)
    with pytest.raises(ValueError, match='1000 ft'):
        low_altitude_turbulence(1001 * FT, W20_MPS)
    with pytest.raises(ValueError, match='w20'):
        low_altitude_turbulence(10.0, -1.0)
    with pytest.raises(ValueError, match='altitude'):
        low_altitude_turbulence(float('nan'), W20_MPS)


def test_theory_methods_are_the_mil_formulas_and_consistent():
    """The generator's autocorrelation/psd_one_sided methods (used in docs and by callers)
    equal the formulas above, and the formulas are consistent with each other: the PSD
    integrates to sigma^2 = R(0) and is 4 int_0^inf R(tau) cos(2 pi f tau) dtau."""
    gust = make_gust(0.005, seed=0)
    p = light_params()
    f = np.array([0.0, 0.003, 0.02, 0.1, 0.5, 2.0, 10.0])
    lags = np.array([-3.0, 0.0, 0.1, 1.0, 2.6, 10.0, 40.0])
    for i, axis in enumerate(AXES):
        np.testing.assert_allclose(gust.psd_one_sided(axis, f), theory_psd(axis, f), rtol=1e-12)
        np.testing.assert_allclose(gust.autocorrelation(axis, lags),
                                   theory_autocorrelation(axis, lags), rtol=1e-12)
        sigma2 = p.sigma[i] ** 2
        assert theory_autocorrelation(axis, 0.0) == pytest.approx(sigma2, rel=1e-14)
        total, _ = integrate.quad(lambda x: theory_psd(axis, x), 0, np.inf, limit=200)
        assert total == pytest.approx(sigma2, rel=1e-7)
        for fk in (0.01, 0.1, 1.0):
            transform, _ = integrate.quad(lambda t: theory_autocorrelation(axis, t), 0, np.inf,
                                          weight='cos', wvar=2 * np.pi * fk)
            assert 4 * transform == pytest.approx(float(theory_psd(axis, fk)), rel=1e-6)
    np.testing.assert_allclose(gust.time_constants,
                               [theory_time_constant(axis) for axis in AXES], rtol=1e-14)
    np.testing.assert_array_equal(gust.sigma, p.sigma)
    np.testing.assert_array_equal(gust.length_scales, p.length_scales)


def test_closed_form_zoh_matches_cont2discrete():
    """The closed-form ZOH models equal scipy.signal.cont2discrete's, as state space and as
    the transfer function (b, a) that lfilter runs."""
    c = math.sqrt(3)
    for x in (1e-4, 2.3e-3, 0.0154, 0.3, 2.0):
        tau, dt = 1.7, 1.7 * x
        model = _zoh_first_order(x)
        bd, ad, _ = signal.cont2discrete(([1.0], [tau, 1.0]), dt, method='zoh')
        np.testing.assert_allclose(model.a, ad, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(model.b, np.ravel(bd), rtol=1e-9, atol=1e-15)
        model = _zoh_dryden_lateral(x)
        A = np.array([[-1.0, 1.0], [0.0, -1.0]]) / tau
        B = np.array([[0.0], [1.0 / tau]])
        Ad, Bd, *_ = signal.cont2discrete((A, B, model.C, np.zeros((1, 1))), dt, method='zoh')
        np.testing.assert_allclose(model.Ad, Ad, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(model.Bd, Bd, rtol=1e-9, atol=1e-15)
        bd, ad, _ = signal.cont2discrete(([c * tau, 1.0], [tau ** 2, 2 * tau, 1.0]), dt,
                                         method='zoh')
        np.testing.assert_allclose(model.a, ad, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(model.b, np.ravel(bd), rtol=1e-7, atol=1e-13)


def impulse_response(b: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
    impulse = np.zeros(n)
    impulse[0] = 1.0
    return signal.lfilter(b, a, impulse)


@pytest.mark.parametrize('dt', [0.001, 0.005, 0.02, 0.1])
def test_discrete_sequence_variance_is_sigma_squared(dt):
    """Deterministic check of the noise scaling (no sampling error).

    The generated sequence is y_k = sigma sum_j h_j n_{k-j}, n ~ N(0, 1), so its variance is
    sigma^2 sum h_j^2 with h the impulse response of the filter lfilter runs.  That must be
    what stationary_variance reports, and it must be sigma^2 up to the effect of holding the
    driving noise over dt: exactly 2 tanh(x/2) / x for u, O(x^2) for v, w (x = dt / tau).
    """
    gust = make_gust(dt, seed=0)
    x = dt / np.array([theory_time_constant(axis) for axis in AXES])
    impulse_variance = np.array([
        np.sum(impulse_response(b, a, math.ceil(40 / xi)) ** 2)
        for (b, a), xi in zip(gust._filters, x)]) * light_params().sigma ** 2
    np.testing.assert_allclose(gust.stationary_variance, impulse_variance, rtol=1e-9)
    ratio = gust.stationary_variance / light_params().sigma ** 2
    assert ratio[0] == pytest.approx(2 * math.tanh(x[0] / 2) / x[0], rel=1e-9)
    assert np.all(np.abs(ratio[1:] - 1) < x[1:] ** 2), (ratio, x)


def test_stationary_start_covariance_of_lfilter_state():
    """reset() draws the lfilter (transposed direct form II) state from its exact stationary
    covariance.  For y_k = z0_k and z1_k = b2 n_{k-1} - a2 y_{k-1} (strictly proper filter):
    var z0 = g0, cov(z0, z1) = b2 h1 - a2 g1, var z1 = b2^2 + a2^2 g0, with g_j the
    autocovariances sum_i h_i h_{i+j} of the unit-input sequence."""
    gust = make_gust(0.005, seed=0)
    for index, ((b, a), factor) in enumerate(zip(gust._filters, gust._state_factor)):
        n = math.ceil(40 * theory_time_constant(AXES[index]) / gust.dt)
        h = impulse_response(b, a, n)
        g0, g1 = np.dot(h, h), np.dot(h[:-1], h[1:])
        if index == 0:
            expected = np.array([[g0]])
        else:
            c01 = b[2] * h[1] - a[2] * g1
            expected = np.array([[g0, c01], [c01, b[2] ** 2 + a[2] ** 2 * g0]])
        np.testing.assert_allclose(factor @ factor.T, expected, rtol=1e-8, atol=1e-10 * g0)


# ---------------------------------------------------------------------------------------
# Statistics of the generated sequence
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize('dt, seed', [(0.005, 11), (0.02, 12), (0.1, 13)])
def test_sample_variance_matches_sigma_squared(dt, seed):
    """Mean square per axis over 8000 u-correlation times, after 5 L/V of start-up."""
    gust = make_gust(dt, seed)
    tau_max = max(theory_time_constant(axis) for axis in AXES)
    discard = math.ceil(5 * tau_max / dt)
    n = math.ceil(8000 * tau_max / dt)
    gust.sample(discard)
    sum_squares = np.zeros(3)
    remaining = n
    while remaining:
        chunk = to_uvw(gust, gust.sample(min(CHUNK, remaining)))
        sum_squares += np.sum(chunk ** 2, axis=0)
        remaining -= chunk.shape[0]
    mean_square = sum_squares / n
    for i, axis in enumerate(AXES):
        se = mean_square_standard_error(axis, dt, n)
        sigma2 = light_params().sigma[i] ** 2
        assert abs(mean_square[i] - sigma2) < N_SE * se, (
            f'{axis}: mean square {mean_square[i]:.5f} vs sigma^2 {sigma2:.5f}, '
            f'4 SE = {N_SE * se:.5f} (dt = {dt})')


def test_stationary_start():
    """reset() draws the state from the stationary distribution: the first sample after a
    reset already has variance sigma^2 (a zero start would give 0)."""
    gust = make_gust(0.005, seed=21)
    resets = 4000
    first = np.empty((resets, 3))
    for j in range(resets):
        gust.reset()
        first[j] = to_uvw(gust, gust.step()[None, :])[0]
    mean_square = np.mean(first ** 2, axis=0)
    sigma2 = light_params().sigma ** 2
    se = sigma2 * math.sqrt(2.0 / resets)               # independent draws
    assert np.all(np.abs(mean_square - sigma2) < N_SE * se), (mean_square, sigma2)


def bartlett_autocovariance_se(axis: str, dt: float, n: int, lag: int) -> float:
    """Standard error of c_k = mean(x_i x_{i+k}) over n - k products (zero-mean Gaussian):
    Var(c_k) ~= (1 / (n - k)) sum_m [R(m)^2 + R(m + k) R(m - k)] (Bartlett 1946)."""
    extent = math.ceil(40 * theory_time_constant(axis) / dt) + lag
    m = np.arange(-extent, extent + 1)
    r = lambda j: theory_autocorrelation(axis, j * dt)   # noqa: E731
    return math.sqrt(np.sum(r(m) ** 2 + r(m + lag) * r(m - lag)) / (n - lag))


def test_sample_autocorrelation_matches_theory():
    dt, n = 0.02, 2 ** 21                               # 41 943 s, 4800 u-correlation times
    gust = make_gust(dt, seed=31)
    uvw = to_uvw(gust, np.concatenate([gust.sample(CHUNK) for _ in range(n // CHUNK)]))
    failures = []
    for i, axis in enumerate(AXES):
        x = uvw[:, i]
        tau = theory_time_constant(axis)
        # Lags spanning the positive lobe, the zero crossing (v, w: 2 tau) and the negative
        # lobe (v, w: 3 tau, R = -e^-3 sigma^2 / 2).
        for lag_in_tau in (0.25, 0.5, 1.0, 2.0, 3.0):
            k = round(lag_in_tau * tau / dt)
            estimate = np.dot(x[:n - k], x[k:]) / (n - k)
            theory = float(theory_autocorrelation(axis, k * dt))
            se = bartlett_autocovariance_se(axis, dt, n, k)
            if abs(estimate - theory) >= N_SE * se:
                failures.append(f'{axis} lag {k * dt:.2f} s: {estimate:.5f} vs R {theory:.5f}, '
                                f'4 SE {N_SE * se:.5f}')
    assert not failures, failures


@pytest.mark.parametrize('dt, seed', [(0.02, 41), (0.005, 42)])
def test_welch_psd_matches_theory_in_bands(dt, seed):
    """One-sided Welch PSD per Hz vs 2 pi |H(j 2 pi f)|^2, band-averaged.

    32 consecutive blocks of 1310.72 s (150 u-correlation times) each give a Welch estimate
    (327.68 s Hann segments, 50 % overlap, df = 0.003 Hz); the standard error of each band
    average is the scatter over blocks / sqrt(32) (a t statistic with 31 degrees of
    freedom: P(|t| > 4) = 4e-4 per check).  Bands start at >= 3 bins, clear of the window's
    DC leakage, and stop at 1.5 Hz, where the sampled sequence's PSD is within
    (2 pi f dt)^2 / 12 = 0.3 % (dt = 0.02 s) of the continuous one, a small fraction of
    the tolerance (about 1.7 % in the top band).
    """
    gust = make_gust(dt, seed)
    blocks = 32
    block_n = round(1310.72 / dt)
    nperseg = round(327.68 / dt)
    bands = [(0.01, 0.03), (0.03, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, 1.5)]
    estimates = np.empty((blocks, 3, len(bands)))
    for j in range(blocks):
        uvw = to_uvw(gust, gust.sample(block_n))
        f, pxx = signal.welch(uvw, fs=1.0 / dt, window='hann', nperseg=nperseg,
                              detrend=False, scaling='density', axis=0)
        for b, (lo, hi) in enumerate(bands):
            in_band = (f >= lo) & (f < hi)
            estimates[j, :, b] = pxx[in_band].mean(axis=0)
    mean = estimates.mean(axis=0)
    se = estimates.std(axis=0, ddof=1) / math.sqrt(blocks)
    failures = []
    for i, axis in enumerate(AXES):
        for b, (lo, hi) in enumerate(bands):
            in_band = (f >= lo) & (f < hi)
            theory = theory_psd(axis, f[in_band]).mean()
            if abs(mean[i, b] - theory) >= N_SE * se[i, b]:
                failures.append(f'{axis} {lo}-{hi} Hz: {mean[i, b]:.4g} vs {theory:.4g}, '
                                f'4 SE {N_SE * se[i, b]:.3g}')
    assert not failures, failures


# ---------------------------------------------------------------------------------------
# Seeds, batch generation, frames
# ---------------------------------------------------------------------------------------
def test_same_seed_same_sequence():
    a, b = make_gust(0.005, seed=7), make_gust(0.005, seed=7)
    seq_a = np.array([a.step() for _ in range(2000)])
    seq_b = np.array([b.step() for _ in range(2000)])
    assert np.array_equal(seq_a, seq_b)
    c = make_gust(0.005, seed=8)
    assert not np.any(np.array([c.step() for _ in range(2000)]) == seq_a)


def test_sample_batch_equals_repeated_step_exactly():
    stepped, batched = make_gust(0.005, seed=3), make_gust(0.005, seed=3)
    expected = np.array([stepped.step() for _ in range(3000)])
    got = np.concatenate([batched.sample(1000), [batched.step()], batched.sample(0),
                          batched.sample(1999)])
    assert np.array_equal(got, expected)
    # ... and the states stay in step afterwards, including across reset().
    stepped.reset()
    batched.reset()
    assert np.array_equal(batched.sample(10), np.array([stepped.step() for _ in range(10)]))


def correlation_standard_error(axis_a: str, axis_b: str, dt: float, n: int) -> float:
    """SD of the sample correlation of two independent zero-mean Gaussian sequences:
    Var(r) ~= (1 / n) sum_k rho_a(k) rho_b(k) (Bartlett)."""
    extent = math.ceil(40 * max(theory_time_constant(axis) for axis in AXES) / dt)
    lags = np.arange(-extent, extent + 1) * dt
    rho_a = theory_autocorrelation(axis_a, lags) / theory_autocorrelation(axis_a, 0.0)
    rho_b = theory_autocorrelation(axis_b, lags) / theory_autocorrelation(axis_b, 0.0)
    return math.sqrt(np.sum(rho_a * rho_b) / n)


def sample_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Correlation about the known zero mean."""
    return float(np.dot(x, y) / math.sqrt(np.dot(x, x) * np.dot(y, y)))


def test_different_seeds_uncorrelated():
    dt, n = 0.02, 2 ** 20                                # 2400 u-correlation times
    one, two = make_gust(dt, seed=1), make_gust(dt, seed=2)
    a = to_uvw(one, np.concatenate([one.sample(CHUNK) for _ in range(n // CHUNK)]))
    b = to_uvw(two, np.concatenate([two.sample(CHUNK) for _ in range(n // CHUNK)]))
    failures = []
    for i, axis_a in enumerate(AXES):
        for j, axis_b in enumerate(AXES):
            r = sample_correlation(a[:, i], b[:, j])
            se = correlation_standard_error(axis_a, axis_b, dt, n)
            if abs(r) >= N_SE * se:
                failures.append(f'seed 1 {axis_a} vs seed 2 {axis_b}: r = {r:.4f}, '
                                f'4 SE = {N_SE * se:.4f}')
    assert not failures, failures


def test_axes_of_one_generator_uncorrelated():
    dt, n = 0.02, 2 ** 20
    gust = make_gust(dt, seed=5)
    uvw = to_uvw(gust, np.concatenate([gust.sample(CHUNK) for _ in range(n // CHUNK)]))
    for i, j in ((0, 1), (0, 2), (1, 2)):
        r = sample_correlation(uvw[:, i], uvw[:, j])
        se = correlation_standard_error(AXES[i], AXES[j], dt, n)
        assert abs(r) < N_SE * se, (AXES[i], AXES[j], r, N_SE * se)


def single_axis_params(axis: str) -> DrydenParams:
    sigma = {a: (1.0 if a == axis else 0.0) for a in AXES}
    return DrydenParams(L_u=50.0, L_v=50.0, L_w=10.0,
                        sigma_u=sigma['u'], sigma_v=sigma['v'], sigma_w=sigma['w'])


def test_rotation_by_azimuth():
    """Wind FROM azimuth 0 (north) blows toward -y; from 90 deg (east) toward -x.

    With only u excited, u lies on the ENU y axis at azimuth 0 and on the x axis at 90 deg,
    and the same u sequence (same seed) appears as y at 0 and x at 90 deg (d = (0, -1) and
    (-1, 0)): a counter-clockwise azimuth would flip the sign.  Only v excited: v is east at
    azimuth 0 and south at 90 deg (v = w x u, left of downwind).  w is always up.
    """
    dt, n = 0.02, 500
    u0 = make_gust(dt, 9, 0.0, single_axis_params('u')).sample(n)
    u90 = make_gust(dt, 9, math.pi / 2, single_axis_params('u')).sample(n)
    assert np.all(u0[:, [0, 2]] == 0) and np.all(u0[:, 1] != 0)
    np.testing.assert_allclose(u90[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(u90[:, 0], u0[:, 1], rtol=1e-12)
    v0 = make_gust(dt, 9, 0.0, single_axis_params('v')).sample(n)
    v90 = make_gust(dt, 9, math.pi / 2, single_axis_params('v')).sample(n)
    assert np.all(v0[:, [1, 2]] == 0) and np.all(v0[:, 0] != 0)
    np.testing.assert_allclose(v90[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(v90[:, 1], -v0[:, 0], rtol=1e-12)
    w0 = make_gust(dt, 9, 0.0, single_axis_params('w')).sample(n)
    w90 = make_gust(dt, 9, math.pi / 2, single_axis_params('w')).sample(n)
    assert np.all(w0[:, :2] == 0) and np.array_equal(w0, w90)
    # The documented matrix: columns are the u (downwind), v, w directions in ENU.
    for az, downwind, lateral in ((0.0, (0, -1, 0), (1, 0, 0)),
                                  (math.pi / 2, (-1, 0, 0), (0, -1, 0)),
                                  (math.pi, (0, 1, 0), (-1, 0, 0))):
        rotation = make_gust(dt, 0, az).rotation
        np.testing.assert_allclose(rotation[:, 0], downwind, atol=1e-15)
        np.testing.assert_allclose(rotation[:, 1], lateral, atol=1e-15)
        np.testing.assert_allclose(rotation[:, 2], (0, 0, 1), atol=1e-15)


# ---------------------------------------------------------------------------------------
# Argument validation
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize('airspeed', [0.0, -1.0, float('nan'), float('inf')])
def test_rejects_non_positive_airspeed(airspeed):
    with pytest.raises(ValueError, match='airspeed'):
        DrydenGust(light_params(), airspeed, 0.005, np.random.default_rng(0))


@pytest.mark.parametrize('dt', [0.0, -0.005, float('nan')])
def test_rejects_bad_dt(dt):
    with pytest.raises(ValueError, match='dt'):
        DrydenGust(light_params(), AIRSPEED_MPS, dt, np.random.default_rng(0))


def test_rejects_bad_params_rng_and_axis():
    with pytest.raises(ValueError, match='L_u'):
        DrydenParams(L_u=0.0, L_v=1.0, L_w=1.0, sigma_u=1.0, sigma_v=1.0, sigma_w=1.0)
    with pytest.raises(ValueError, match='sigma_w'):
        DrydenParams(L_u=1.0, L_v=1.0, L_w=1.0, sigma_u=1.0, sigma_v=1.0, sigma_w=-1.0)
    with pytest.raises(TypeError, match='Generator'):
        DrydenGust(light_params(), AIRSPEED_MPS, 0.005, 42)
    gust = make_gust(0.005, 0)
    with pytest.raises(ValueError, match='axis'):
        gust.autocorrelation('x', 0.0)
    with pytest.raises(ValueError, match='axis'):
        gust.psd_one_sided('q', 1.0)
    with pytest.raises(ValueError, match='n must be'):
        gust.sample(-1)
