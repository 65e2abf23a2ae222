"""The analytic noise floor of a Luenberger observer on the held measurement noise
(quad_observers.noise_floor, issue 24): the closed form against seeded Monte-Carlo
simulations of the error recursion, the issue's simulated figures, and a real
NeuralLuenbergerObserver with its network removed (weights zero, adapt false, model_prior
none) on a truth at rest.

Tolerances. A Monte-Carlo MSE is a mean of strongly correlated squares (the noise is held
for 20 steps, the error decays with time constant ~1/omega), so its standard error is not
sigma^2 / sqrt(N). It is estimated from independent pieces instead: R independent replicas
(separate noise streams, each after a burn-in of 30 time constants, so each replica's MSE
is an i.i.d. draw) or, for the one observer run, B = 40 consecutive batches of 10,000 steps
(50 s, at least 150 time constants at omega >= 3 rad/s, where the autocorrelation
(1 + omega t) e^(-omega t) is below 1e-60: independent batch means). The mean of the pieces
is then Student-t distributed around the true MSE with (pieces - 1) degrees of freedom, and
the test allows QUANTILE_P two-sided: |mean - floor| <= t_(1 - p/2, n - 1) * SE, a false
failure about once in 10,000 comparisons (the seeds are fixed, so a run either passes or not;
the bound says the closed form is right to within what that much simulation can resolve).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from coreconfig import configure, hover_control, observer_section

from quad_observers.nn_observer import MLNNObserver, luenberger_gain
from quad_observers.noise_floor import (STATES, held_noise_floor, held_noise_profile,
                                        luenberger_floor, observer_floors)
from quad_observers.registry import default_config as observer_defaults
from quad_plant.dynamics import MEASURED_INDICES
from quad_plant.noise import HeldGaussianNoise
from quad_plant.params import default_config as plant_defaults

DT = 0.005
HOLD = 20
QUANTILE_P = 1e-4
#: The issue's figures (simulated, 400,000 steps): omega (rad/s) -> floor / sigma^2.
ISSUE_FIGURES = {5.0: 0.49, 3.0: 0.32, 2.0: 0.23, 1.0: 0.12, 0.3: 0.04}


def tolerance(pieces: np.ndarray) -> tuple[float, float]:
    """(mean, allowed deviation) of i.i.d. pieces' means (module docstring)."""
    n = len(pieces)
    se = float(np.std(pieces, ddof=1)) / math.sqrt(n)
    return float(np.mean(pieces)), float(stats.t.ppf(1 - QUANTILE_P / 2, n - 1)) * se


def simulate(f1, f2, steps, replicas, seed, burn_in):
    """The error recursion e_k = G e_{k-1} - b n_k, n held for HOLD steps from k = 0 (unit
    variance), `replicas` independent streams at once: the position errors of the steps
    after the burn-in, shape (steps, replicas)."""
    rng = np.random.default_rng(seed)
    total = burn_in + steps
    draws = rng.standard_normal((total // HOLD + 1, replicas))
    p, v = np.zeros(replicas), np.zeros(replicas)
    out = np.empty((steps, replicas))
    for k in range(total):
        n = draws[k // HOLD]
        # x_hat_k = x_hat_{k-1} + dt (A x_hat_{k-1} + F (y_k - C x_hat_{k-1})), truth at
        # rest, y_k = n_k: the estimate after its update with y_k (the one that is scored)
        e = n - p
        p, v = p + DT * (v + f1 * e), v + DT * (f2 * e)
        if k >= burn_in:
            out[k - burn_in] = p            # error = truth (0) - estimate: same square
    return out


@pytest.mark.parametrize('omega', sorted(ISSUE_FIGURES))
def test_the_closed_form_matches_a_monte_carlo_simulation(omega):
    # 64 replicas x 200,000 steps (1,000 s each), burn-in 30 / omega seconds
    burn_in = (int(30 / omega / DT) // HOLD + 1) * HOLD        # a whole number of holds
    errors = simulate(2 * omega, omega ** 2, 200_000, 64, seed=int(omega * 10), burn_in=burn_in)
    mean, allowed = tolerance(np.mean(errors ** 2, axis=0))
    floor = luenberger_floor(omega, DT, HOLD)
    assert abs(mean - floor) <= allowed, (omega, mean, floor, allowed)
    assert allowed < 0.1 * floor                # the check resolves the floor to < 10 %


@pytest.mark.parametrize('omega, figure', sorted(ISSUE_FIGURES.items()))
def test_the_issue_figures(omega, figure):
    assert round(luenberger_floor(omega, DT, HOLD), 2) == figure


def test_the_profile_over_the_hold_phase_is_that_of_the_scored_estimate():
    """Phase m = k % HOLD (m = 0: the step that draws), of the estimate after its update
    with y_k; the one-step-earlier estimate's profile (np.roll by 1) is refused."""
    omega = 5.0
    errors = simulate(2 * omega, omega ** 2, 200_000, 32, seed=7, burn_in=20 * HOLD)
    squares = (errors ** 2).reshape(-1, HOLD, 32)              # (holds, phase, replica)
    per_phase = squares.mean(axis=0)                           # (phase, replica)
    profile = held_noise_profile(2 * omega, omega ** 2, DT, HOLD)
    for m in range(HOLD):
        mean, allowed = tolerance(per_phase[m])
        assert abs(mean - profile[m]) <= allowed, (m, mean, profile[m], allowed)
    # The two timings' profiles differ by a one-phase shift (a few % per phase): per replica,
    # the projection of the measured profile on their difference, about their midpoint, has
    # mean +|delta|^2 / 2 for the scored (updated) estimate, -|delta|^2 / 2 for the earlier one
    shifted = np.roll(profile, 1)
    delta, middle = profile - shifted, (profile + shifted) / 2
    mean, allowed = tolerance(((per_phase - middle[:, None]) * delta[:, None]).sum(axis=0))
    assert abs(mean - delta @ delta / 2) <= allowed and mean - allowed > 0
    assert held_noise_floor(2 * omega, omega ** 2, DT, HOLD) == pytest.approx(np.mean(profile))


def test_white_noise_limit_and_refusals():
    # hold 1 (white noise): the Lyapunov solution of the one-step recursion
    f1, f2 = 10.0, 25.0
    G = np.array([[1 - DT * f1, DT], [-DT * f2, 1]])
    b = DT * np.array([f1, f2])
    P = np.zeros((2, 2))
    for _ in range(20_000):
        P = G @ P @ G.T + np.outer(b, b)
    assert held_noise_floor(f1, f2, DT, 1) == pytest.approx(P[0, 0], rel=1e-9)
    with pytest.raises(ValueError, match='no steady state'):
        held_noise_floor(2 * 500.0, 500.0 ** 2, DT, HOLD)     # Euler-unstable
    with pytest.raises(ValueError, match='hold_steps'):
        held_noise_floor(f1, f2, DT, 0)
    with pytest.raises(ValueError, match='f1'):
        held_noise_floor(-1.0, f2, DT, HOLD)


def run_config(sets=()):
    return configure(plant_defaults(), observer_defaults(), sets=sets, rate_hz=1.0 / DT)


def test_observer_floors_of_a_run_configuration():
    cfg = run_config()
    variance = cfg['plant']['noise']['variance']
    poles = cfg['mlnn']['observer_poles']
    mlnn = observer_floors(cfg, 'mlnn')
    assert list(mlnn) == list(STATES)
    for state, omega, var in zip(STATES, poles, variance):
        assert mlnn[state] == pytest.approx(luenberger_floor(omega, DT, HOLD) * var, rel=1e-12)
    smo = observer_floors(cfg, 'smo')                 # its linear part: l1, l2
    for state, l1, l2, var in zip(STATES, cfg['smo']['l1'], cfg['smo']['l2'], variance):
        assert smo[state] == pytest.approx(held_noise_floor(l1, l2, DT, HOLD) * var, rel=1e-12)
    assert observer_floors(cfg, 'ekf') is None
    # an instance of the NN class under another name, and the noise switched off
    cfg['run']['observer_classes'] = {'luenberger': 'quad_observers.nn_observer:MLNNObserver'}
    cfg['luenberger'] = dict(cfg['mlnn'], observer_poles=[1.0] * 6)
    assert observer_floors(cfg, 'luenberger')['x'] == pytest.approx(
        luenberger_floor(1.0, DT, HOLD) * variance[0])
    cfg['plant']['noise']['enabled'] = False
    assert set(observer_floors(cfg, 'mlnn').values()) == {0.0}


def network_free_observer(cfg):
    return MLNNObserver(observer_section(cfg, 'mlnn', weights='zero', weights_sha256='',
                                         adapt=False, model_prior='none'), DT)


def test_the_observer_without_its_network_is_the_error_recursion():
    """weights zero, adapt false, model_prior none: g_hat = 0, the estimate follows
    x_hat_k = G x_hat_{k-1} + dt F y_k exactly (to rounding), truth at rest."""
    cfg = run_config()
    obs = network_free_observer(cfg)
    u = hover_control(cfg)
    noise = HeldGaussianNoise(cfg['plant']['noise']['variance'], HOLD, np.random.default_rng(5))
    y = noise.sample(0)
    obs.reset(y, u)
    F = luenberger_gain(cfg['mlnn']['observer_poles'])
    A = np.zeros((12, 12))
    A[range(0, 12, 2), range(1, 12, 2)] = 1.0
    C = np.zeros((6, 12))
    C[range(6), list(MEASURED_INDICES)] = 1.0
    G = np.eye(12) + DT * (A - F @ C)
    x = np.zeros(12)
    x[list(MEASURED_INDICES)] = y
    for k in range(1, 2000):
        y = noise.sample(k)
        x = G @ x + DT * F @ y
        np.testing.assert_allclose(obs.step(y, u, DT), x, rtol=0, atol=1e-12)


def test_a_real_observer_without_its_network_sits_on_the_floor():
    """Truth at rest, y = the plant's held noise (variance 0.01, hold 20 steps): over
    400,000 steps after a 10 s burn-in, each channel's MSE is its floor (40 batch means,
    module docstring)."""
    cfg = run_config()
    obs = network_free_observer(cfg)
    u = hover_control(cfg)
    variance = cfg['plant']['noise']['variance']
    noise = HeldGaussianNoise(variance, HOLD, np.random.default_rng(2024))
    obs.reset(noise.sample(0), u)
    burn_in, steps = 2000, 400_000
    squares = np.empty((steps, 6))
    for k in range(1, burn_in + steps + 1):
        x = obs.step(noise.sample(k), u, DT)
        if k > burn_in:
            squares[k - burn_in - 1] = x[list(MEASURED_INDICES)] ** 2
    floors = observer_floors(cfg, 'mlnn')
    for j, state in enumerate(STATES):
        mean, allowed = tolerance(squares[:, j].reshape(40, -1).mean(axis=1))
        assert abs(mean - floors[state]) <= allowed, (state, mean, floors[state], allowed)
        assert allowed < 0.1 * floors[state]
