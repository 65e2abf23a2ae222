"""score.json's additive sections of issue 14 (all twelve states): `mse_rates` (the rate
estimates' MSE) and `convergence` (each observer's time to converge after its reset), on
synthetic series with known errors, and on a short in-process flight scored from its bag
and from its messages (the same numbers). No ROS graph."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quad_msgs_py import convert as C
from quad_bringup.evaluate.flightdata import FlightData, Series
from quad_bringup.evaluate.score import (NEVER, RATE_NAMES, convergence_row, mse_rates_row,
                                         mse_row, noise_threshold, score_received)
from quad_bringup.evaluate.summary import format_summary_table, summarise
from quad_plant.dynamics import MEASURED_INDICES, RATE_INDICES

RATE = 200
SIGMA = [0.1] * 6
#: score.json's keys of schema 1 before issue 14 (`stale`, `window`, `problems` only when
#: they apply), and the keys issue 14 adds.
SCHEMA_1_KEYS = {'schema', 'case', 'seed', 'duration_s', 'steps', 'feedback', 'mse',
                 'tracking_rmse', 'control', 'events', 'outcome', 'plant'}
NEW_KEYS = {'mse_rates', 'convergence'}


def _stamps(k0, k1):
    return np.array([C.stamp_ns(k, RATE) for k in range(k0, k1)], dtype=np.int64)


def _truth(n=2000):
    """A smooth 12-state truth over n steps."""
    t = np.arange(n) / RATE
    x = np.zeros((n, 12))
    for j in range(12):
        x[:, j] = 0.3 * np.sin(0.7 * t + j) + 0.05 * j
    return Series(_stamps(0, n), x)


def _estimate(truth, k0, err6):
    """Estimates from step k0 on: the truth plus err6 (rows k0.., 6 columns) on the
    measured states (the rates exact)."""
    est = truth.array[k0:].copy()
    est[:, list(MEASURED_INDICES)] -= err6
    return Series(truth.stamps[k0:], est)


def _brute_force(truth, est, sigma, window_s=1.0):
    """The criterion of convergence_row, by a plain loop: the reference."""
    stamps = [s for s in est.stamps.tolist() if s in truth]
    t0 = stamps[0]
    err = np.array([truth[s][list(MEASURED_INDICES)] - est[s][list(MEASURED_INDICES)]
                    for s in stamps])
    err[:, 3:] = np.arctan2(np.sin(err[:, 3:]), np.cos(err[:, 3:]))
    w = int(round(window_s * 1e9))
    ok = []
    for i, s in enumerate(stamps):
        if s < t0 + w:
            continue
        win = err[[j for j, u in enumerate(stamps) if s - w < u <= s]]
        ok.append((s, all(math.sqrt(np.mean(win[:, c] ** 2)) < sigma[c] for c in range(6))))
    at = None
    for s, good in reversed(ok):
        if not good:
            break
        at = s
    return NEVER if at is None else (at - t0) / 1e9


# --- mse_rates ---------------------------------------------------------------------------
def test_rates_mse_of_known_errors_with_the_window_of_mse_row():
    truth = _truth(400)
    est = truth.array.copy()
    offsets = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    est[:, list(RATE_INDICES)] += offsets               # constant rate errors
    est[:, 6] += 2 * math.pi                            # an angle off by a turn: no rate error
    half = np.arange(400) >= 200
    est[half, 11] += 1.0                                # psi_dot: 0.6 then 1.6
    estimate = Series(truth.stamps[50:], est[50:])      # started at step 50
    row = mse_rates_row(truth, estimate)
    assert list(row)[:6] == list(RATE_NAMES)
    for name, off in zip(RATE_NAMES[:5], offsets[:5]):
        assert row[name] == pytest.approx(off ** 2, rel=1e-12)
    assert row['psi_dot'] == pytest.approx((150 * 0.36 + 200 * 1.6 ** 2) / 350, rel=1e-12)
    base = mse_row(truth, estimate, MEASURED_INDICES)
    assert (row['n'], row['t_start'], row['t_end']) == (350, 0.25, 1.995)
    assert (row['n'], row['t_start'], row['t_end']) == (base['n'], base['t_start'],
                                                         base['t_end'])
    windowed = mse_rates_row(truth, estimate, window=(1.0, 1.5))
    assert (windowed['n'], windowed['t_start'], windowed['t_end']) == (101, 1.0, 1.5)
    assert windowed['psi_dot'] == pytest.approx(1.6 ** 2, rel=1e-12)
    assert mse_rates_row(truth, estimate, window=(5.0, 6.0)) is None
    six_wide = Series(truth.stamps, truth.array[:, list(MEASURED_INDICES)])
    assert mse_rates_row(truth, six_wide) is None       # no rates (the measurement's width)


# --- convergence -------------------------------------------------------------------------
def test_converges_at_the_known_time_measured_from_the_reset():
    truth = _truth(2000)
    k0 = 100                                             # reset (first estimate) at 0.5 s
    n = 2000 - k0
    err = np.zeros((n, 6))
    err[:, :] = 0.01
    err[: 600 - k0, 2] = 0.5                            # z off by 0.5 m until t = 3 s
    err[:, 5] += 2 * math.pi                            # psi off by one turn: wrapped away
    row = convergence_row(truth, _estimate(truth, k0, err), SIGMA)
    # window (t - 1, t] holds samples i-199..i; z's RMS 0.5 sqrt(m/200) < 0.1 needs at most
    # 7 of them bad: i >= 792, t = 3.96 s
    assert row['t_abs_s'] == 3.96
    assert row['t_s'] == pytest.approx(3.46, abs=1e-12)
    assert row['reset_t_s'] == 0.5 and row['t_end'] == 9.995 and row['n'] == n
    assert row['window_s'] == 1.0 and row['threshold'] == SIGMA
    assert row['final_rms'] == pytest.approx([0.01] * 6, rel=1e-6)
    assert row['t_s'] == pytest.approx(_brute_force(truth, _estimate(truth, k0, err), SIGMA))


def test_converged_from_the_start_is_the_first_full_window():
    truth = _truth(600)
    row = convergence_row(truth, _estimate(truth, 0, np.full((600, 6), 0.05)), SIGMA)
    assert (row['t_s'], row['t_abs_s']) == (1.0, 1.0)   # earliest: one full second behind


def test_never_converges():
    truth = _truth(1000)
    err = np.full((1000, 6), 0.01)
    err[:, 4] = 0.2                                     # theta always twice the noise sd
    row = convergence_row(truth, _estimate(truth, 0, err), SIGMA)
    assert row['t_s'] == NEVER and row['t_abs_s'] == NEVER
    assert row['final_rms'][4] == pytest.approx(0.2)
    short = convergence_row(truth, _estimate(truth, 850, np.zeros((150, 6))), SIGMA)
    assert short['t_s'] == NEVER and short['final_rms'] is None    # under 1 s of estimates


def test_converges_then_diverges_is_never_and_a_relapse_counts_from_after_it():
    truth = _truth(2000)
    err = np.full((2000, 6), 0.01)
    err[1600:, 0] = 0.3                                 # fine until 8 s, then x off
    row = convergence_row(truth, _estimate(truth, 0, err), SIGMA)
    assert row['t_s'] == NEVER                          # below sigma from 1 s, did not stay
    relapse = np.full((2000, 6), 0.01)
    relapse[1000:1100, 3] = 0.4                         # phi off for 0.5 s at 5 s
    row = convergence_row(truth, _estimate(truth, 0, relapse), SIGMA)
    # bad while the window holds more than 12 of the 100 bad samples (0.4 sqrt(m/200) >=
    # 0.1 for m >= 12.5): the last bad window ends at index 1100 + 199 - 13 = 1286
    assert row['t_abs_s'] == pytest.approx(1287 / RATE, abs=1e-12)
    assert row['t_s'] == pytest.approx(_brute_force(truth, _estimate(truth, 0, relapse),
                                                    SIGMA))


def test_vectorised_equals_the_plain_loop_on_noisy_errors_with_gaps():
    rng = np.random.default_rng(3)
    truth = _truth(900)
    decay = np.exp(-np.arange(900) / 120.0)[:, None]
    err = 0.5 * decay * rng.standard_normal((900, 6)) + 0.03 * rng.standard_normal((900, 6))
    est = _estimate(truth, 0, err)
    keep = np.ones(900, bool)
    keep[rng.choice(900, 120, replace=False)] = False   # steps without an estimate
    est = est.take(keep)
    row = convergence_row(truth, est, SIGMA)
    assert row['t_s'] != NEVER
    assert row['t_s'] == pytest.approx(_brute_force(truth, est, SIGMA), abs=1e-12)


def test_a_huge_error_keeps_the_rolling_sums_exact():
    truth = _truth(1200)
    err = np.full((1200, 6), 0.001)
    err[:400, 1] = 1e9                                  # a diverged start, then fine
    err[50, 2] = np.inf                                 # even a non-finite error
    row = convergence_row(truth, _estimate(truth, 0, err), SIGMA)
    assert row['t_abs_s'] == 2.995                      # the first window without it
    assert row['final_rms'] == pytest.approx([0.001] * 6, rel=1e-6)


def test_no_threshold_without_noise_or_configuration():
    cfg = {'config': {'plant': {'noise': {'enabled': True, 'variance': [0.01] * 5 + [0.04]}}}}
    assert noise_threshold(cfg) == ([0.1] * 5 + [0.2], None)
    off = {'config': {'plant': {'noise': {'enabled': False, 'variance': [0.01] * 6}}}}
    for run in (off, None, {}, {'config': {'plant': {'noise': {'variance': [0.0] * 6}}}}):
        sigma, why = noise_threshold(run)
        assert sigma is None and why.endswith('no threshold')
    truth = _truth(400)
    sigma, why = noise_threshold(off)
    row = convergence_row(truth, _estimate(truth, 0, np.zeros((400, 6))), sigma, reason=why)
    assert row['t_s'] is None and row['t_abs_s'] is None and row['threshold'] is None
    assert row['reason'] == why and row['final_rms'] == [0.0] * 6


# --- a flight: bag path == received path; schema 1's keys kept -----------------------------
@pytest.fixture(scope='module')
def flown(tmp_path_factory):
    from quad_bringup.config import resolve
    from quad_bringup.evaluate.sweep import fly_run
    cfg = resolve(None, ['run.observers=[ekf,smo]', 'controller.feedback=ekf'], case='A',
                  seed=1, duration_s=3)
    root = tmp_path_factory.mktemp('states')
    with_bag = fly_run(cfg, root / 'bag', 'inprocess', bag=True)
    without = fly_run(cfg, root / 'nobag', 'inprocess', bag=False)
    return cfg, root, with_bag, without


def test_bag_and_received_scores_are_identical(flown):
    _, root, with_bag, without = flown
    assert json.dumps(with_bag, sort_keys=True) == json.dumps(without, sort_keys=True)
    assert ((root / 'bag' / 'score.json').read_bytes()
            == (root / 'nobag' / 'score.json').read_bytes())
    for name in ('ekf', 'smo'):
        assert set(with_bag['mse_rates'][name]) == set(RATE_NAMES) | {'n', 't_start', 't_end'}
        assert with_bag['mse_rates'][name]['n'] == with_bag['mse'][name]['n'] == 600
        conv = with_bag['convergence'][name]
        assert conv['reset_t_s'] == 0.0 and conv['threshold'] == pytest.approx([0.1] * 6)
        assert conv['t_s'] == NEVER or 1.0 <= conv['t_s'] <= 2.995
    assert 'measurement' not in with_bag['mse_rates']
    assert 'measurement' not in with_bag['convergence']


def test_the_estimates_are_twelve_wide_in_both_paths(flown):
    from quad_bringup.engine.inprocess import fly
    cfg, root, _, _ = flown
    from_bag = FlightData(root / 'bag' / 'flight')
    received = FlightData.receiving(cfg)
    fly(json.loads(json.dumps(cfg)), on_message=received.add_message)
    received.finish()
    for name in ('ekf', 'smo'):
        a, b = from_bag.estimates[name], received.estimates[name]
        assert a.array.shape == b.array.shape == (600, 12)
        assert a.array.tobytes() == b.array.tobytes()
    assert json.dumps(score_received(received), sort_keys=True) == json.dumps(
        json.loads((root / 'bag' / 'score.json').read_text()), sort_keys=True)


def test_schema_1_keys_are_kept_and_the_new_ones_added(flown):
    _, _, score, _ = flown
    assert SCHEMA_1_KEYS <= set(score) and NEW_KEYS <= set(score)
    assert set(score) - SCHEMA_1_KEYS - NEW_KEYS <= {'stale', 'window', 'problems'}
    assert score['schema'] == 1
    for row in score['mse'].values():                   # Table 4's rows as they were
        assert set(row) == {'x', 'y', 'z', 'phi', 'theta', 'psi', 'n', 't_start', 't_end'}


# --- summary -----------------------------------------------------------------------------
def test_summary_of_rates_and_convergence():
    def score(seed, t_s, rate):
        rates = dict.fromkeys(RATE_NAMES, rate)
        return {'case': 'A', 'seed': seed, 'feedback': 'smo', 'outcome': 'completed',
                'mse': {}, 'mse_rates': {'smo': dict(rates, n=100, t_start=0.0, t_end=0.5)},
                'convergence': {'smo': {'t_s': t_s}}}
    scores = [score(1, 2.0, 0.1), score(2, 4.0, 0.3), score(3, NEVER, 0.2), score(4, None, 0.4)]
    summary = summarise(scores)
    rates = summary['mse_rates']['A']['smo']
    assert rates['n'] == 4 and rates['seeds'] == [1, 2, 3, 4]
    assert rates['x_dot']['mean'] == pytest.approx(0.25) and rates['samples']['mean'] == 100
    conv = summary['convergence']['A']['smo']
    assert (conv['n'], conv['converged'], conv['never'], conv['no_threshold']) == (4, 2, 1, 1)
    assert conv['converged_seeds'] == [1, 2]
    assert conv['t_s']['mean'] == 3.0 and conv['t_s']['sd'] == pytest.approx(math.sqrt(2))
    table = format_summary_table(summary)
    assert '| A | smo | 4 (1, 2, 3, 4) | 2 | 1, 1 without threshold | 3.000 ± 1.414 |' in table
    old = summarise([{k: v for k, v in s.items() if k not in NEW_KEYS} for s in scores])
    assert old['mse_rates'] == {} and old['convergence'] == {}
    assert 'Time to converge' not in format_summary_table(old)
