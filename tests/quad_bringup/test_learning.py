"""quad_bringup.evaluate.learning (docs/learning.md) on short in-process case-B flights: the
offline replay is the flight's observer (its estimates equal the bag's bit for bit, and the
network output it records is the one eq. (10) integrated), the true residual agrees with the
plant's own model on a flight without wind and noise, the window metrics, and
`quad plot BAG --learning` writing the figure and the JSON. No ROS graph."""
from __future__ import annotations

import json

import numpy as np
import pytest

from evalutil import png_size

from quad_bringup.cli import main
from quad_bringup.config import resolve
from quad_bringup.evaluate import learning as L
from quad_bringup.evaluate.plot import figure_spec
from quad_bringup.evaluate.flightdata import FlightData
from quad_bringup.evaluate.sweep import fly_run
from quad_plant.dynamics import MEASURED_INDICES, RATE_INDICES

OBSERVERS = ['run.observers=[mlnn,ekf]', 'controller.feedback=ekf']


def _flight(tmp_path_factory, name, sets, duration_s):
    run = tmp_path_factory.mktemp('learning') / name
    cfg = resolve(None, OBSERVERS + sets, case='B', seed=1, duration_s=duration_s)
    fly_run(cfg, run, 'inprocess')
    return run


@pytest.fixture(scope='module')
def noisy_run(tmp_path_factory):
    """Case B, wind and held noise (the defaults), 6 s: lifts off at 4.3 s."""
    return _flight(tmp_path_factory, 'B-noisy', [], 6)


@pytest.fixture(scope='module')
def clean_run(tmp_path_factory):
    """Case B without wind and noise, 6 s: lifts off at 4.3 s."""
    return _flight(tmp_path_factory, 'B-clean',
                   ['plant.wind.enabled=false', 'plant.noise.enabled=false'], 6)


@pytest.fixture(scope='module')
def noisy_trace(noisy_run):
    return L.learning_trace(noisy_run, 'mlnn')


def test_the_replay_gives_the_bags_estimates_bit_for_bit(noisy_trace):
    n = len(noisy_trace['t'])
    assert n == 1200
    assert noisy_trace['replayed_steps'] == n
    assert noisy_trace['replay_compared'] == n
    assert noisy_trace['replay_max_abs_diff'] == 0.0
    np.testing.assert_array_equal(noisy_trace['estimate'], noisy_trace['bag_estimate'])
    assert noisy_trace['events'] == []
    assert (noisy_trace['case'], noisy_trace['observer'], noisy_trace['feedback']) == \
        ('B', 'mlnn', 'ekf')


def test_the_recorded_network_output_is_what_eq_10_integrated(noisy_trace, noisy_run):
    """rate_{k+1} = rate_k + dt (f_nom(x_hat_k, u_{k-1}) + net_k + omega^2 e_k): the estimate
    published at step k from the recorded g_hat (to the wire's round trip of the rates)."""
    cfg = json.loads((noisy_run / 'config.json').read_text())
    dt = 1.0 / cfg['run']['rate_hz']
    omega2 = np.square(cfg['mlnn']['observer_poles'])
    est = noisy_trace['estimate']
    y = FlightData(noisy_run / 'flight').measurement.array
    # x_hat at the start of step k: the previous estimate (the reset's y_0, rates 0 at k = 0)
    start = np.vstack([np.zeros(12), est[:-1]])
    start[0, list(MEASURED_INDICES)] = y[0]
    e = y - start[:, list(MEASURED_INDICES)]
    e[:, 5] = (e[:, 5] + np.pi) % (2 * np.pi) - np.pi
    predicted = start[:, list(RATE_INDICES)] + dt * (noisy_trace['g_hat'] + omega2 * e)
    np.testing.assert_allclose(est[:, list(RATE_INDICES)], predicted, rtol=0, atol=1e-9)
    assert np.all(np.abs(noisy_trace['network']) > 0)      # the network's part is in it


def test_the_residual_is_the_plants_truth(clean_run):
    """The difference quotient of the true rates against the plant's eq. (1) with the case's
    parameters and the applied rotor speeds: the step's trapezoid mean agrees to O(dt^2)
    while airborne (the instantaneous value at t_k to O(dt)); the residual is that minus
    f_nom(x_k, u_{k-1})."""
    trace = L.learning_trace(clean_run, 'mlnn')
    assert trace['replay_max_abs_diff'] == 0.0
    assert not np.any(trace['wind'])
    fd, model = trace['true_acceleration'], trace['true_acceleration_model']
    air = trace['airborne']
    assert 200 <= air.sum() < len(air)
    sel = air[:-1]
    scale = np.max(np.abs(fd[:-1][sel]), axis=0)
    trapezoid = 0.5 * (model[:-1] + model[1:])
    worst = np.max(np.abs(fd[:-1][sel] - trapezoid[sel]), axis=0)
    assert np.all(worst <= 2e-3 * np.maximum(scale, 1e-3)), (worst, scale)
    instant = np.max(np.abs(fd[:-1][sel] - model[:-1][sel]), axis=0)
    assert np.all(instant <= 5e-2 * np.maximum(scale, 1e-3)), (instant, scale)
    np.testing.assert_array_equal(trace['residual'], fd - trace['nominal'])
    # case B (1.7 kg, b 3.5e-5) on the nominal model (0.65 kg, b 3.13e-5): airborne, the
    # residual z acceleration is about -(b_A / b_B m_B / m_A - 1) g = -13.1 m/s^2
    late = air & (trace['t'] > 5.0)
    assert -14.5 < np.mean(trace['residual'][late, 2]) < -11.5


def test_window_metrics_of_a_synthetic_trace():
    t = np.arange(0, 20.0, 0.01)
    residual = np.zeros((len(t), 6))
    residual[:, 2] = -10.0
    network = np.zeros((len(t), 6))
    network[:, 2] = np.where(t < 10.0, -10.0 * t / 10.0, -10.0)   # learns the offset by 10 s
    network[:, 3] = 1.0                                            # never: a bias on phi
    residual[:, 3] = np.sin(t)
    trace = {'t': t, 'network': network, 'residual': residual, 'rate_hz': 100.0,
             'observer': 'mlnn', 'case': 'B', 'seed': 1, 'feedback': 'ekf',
             'outcome': 'completed', 'tracking_rmse': {}, 'rate_scale': 0.001, 'adapt': True,
             'model_prior': 'nominal', 'replay_max_abs_diff': 0.0, 'replay_compared': 0}
    m = L.learning_metrics(trace)
    assert [w['t0'] for w in m['windows']] == [0.0, 5.0, 10.0, 15.0]
    assert m['windows'][2]['rms_error']['zddot'] == pytest.approx(0.0, abs=1e-12)
    assert m['windows'][0]['rms_residual']['zddot'] == pytest.approx(10.0)
    assert m['learned_at_s']['zddot'] == 5.0        # window [5, 10): error RMS 2.9 <= 5
    assert m['learned_at_s']['phiddot'] is None
    assert m['learned_at_s']['xddot'] is None       # a zero residual is never "learned"
    assert m['final']['t0'] == pytest.approx(10.0)
    assert m['final']['mean_residual']['zddot'] == pytest.approx(-10.0)
    assert m['final']['mean_network']['zddot'] == pytest.approx(-10.0)
    assert m['network_trend_per_s']['zddot'] < 0
    assert m['ground_samples_left_out'] == 0
    json.dumps(m)
    # the steps on the ground are left out unless asked for
    trace['airborne'] = t >= 5.0
    m = L.learning_metrics(trace)
    assert [w['t0'] for w in m['windows']] == [5.0, 10.0, 15.0]
    assert m['ground_samples_left_out'] == 500 and m['learned_at_s']['zddot'] == 5.0
    assert len(L.learning_metrics(trace, airborne_only=False)['windows']) == 4


def test_quad_plot_learning_writes_the_figure_and_the_metrics(noisy_run, noisy_trace, capsys):
    assert main(['plot', str(noisy_run / 'flight'), '--learning']) == 0
    png = noisy_run / 'plots' / 'mlnn-learning.png'
    metrics = json.loads((noisy_run / 'plots' / 'mlnn-learning.json').read_text())
    assert png_size(png) == (880, 600)
    assert metrics['channels'] == list(L.CHANNELS)
    assert metrics['window_s'] == 5.0 and [w['t0'] for w in metrics['windows']] == [0.0, 5.0]
    assert metrics['airborne_only'] and 800 < metrics['ground_samples_left_out'] < 1000
    assert metrics['replay_max_abs_diff'] == 0.0
    assert set(metrics['final']['rms_error']) == set(L.CHANNELS)
    assert not (noisy_run / 'plots' / 'states.png').exists()      # only the learning plot
    spec = figure_spec(L.build_figure(noisy_trace, metrics))
    assert [ax['ylabel'] for ax in spec['axes']] == [
        f'{c} ({u})' for c, u in zip(L.CHANNELS, L.CHANNEL_UNITS)]
    assert spec['legend'] == ['on the ground', 'true residual', 'network output',
                              'true residual (1 s mean)', 'network output (1 s mean)']
    # a run folder works too, and NAME picks the observer; the EKF has no network
    out = noisy_run / 'other'
    assert main(['plot', str(noisy_run), '--learning', 'mlnn', '--out', str(out)]) == 0
    assert (out / 'mlnn-learning.json').is_file()
    capsys.readouterr()
    assert main(['plot', str(noisy_run), '--learning', 'ekf']) == 2
    assert 'not a neural observer' in capsys.readouterr().err
