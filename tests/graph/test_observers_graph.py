"""Every built-in observer side by side in the node graph, each in turn feeding the controller.

The default `quad fly` (case A, 100 s, mlnn, shlnn, ekf and smo, MLNN feedback) and three
shorter flights with shlnn, ekf and smo feeding; every assertion reads the run folder or the
bag (rosbags reader), never the nodes' state.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from graphutil import fly, leftover_pids, read_bag_rosbags

from quad_msgs_py import topics as T
from quad_observers.weights import file_sha256, shipped_path

pytestmark = pytest.mark.graph

OBSERVERS = ('mlnn', 'shlnn', 'ekf', 'smo')
SHORT_S = 20.0


@pytest.fixture(scope='module')
def default_flight(tmp_path_factory):
    return fly(tmp_path_factory.mktemp('default') / 'run')


@pytest.fixture(scope='module')
def feedback_flights(tmp_path_factory):
    base = tmp_path_factory.mktemp('feedback')
    return {name: fly(base / name, '--feedback', name, '--duration', str(SHORT_S))
            for name in ('shlnn', 'ekf', 'smo')}


def test_default_flight_has_every_observer_and_mlnn_feedback(default_flight):
    score = default_flight['score']
    assert score['outcome'] == 'completed', score
    assert score['feedback'] == 'mlnn'
    assert score['events'] == [], score['events']
    assert set(score['mse']) == set(OBSERVERS) | {'measurement'}
    for name in OBSERVERS:
        row = score['mse'][name]
        assert row['n'] == 20000
        assert all(np.isfinite(row[s]) for s in ('x', 'y', 'z', 'phi', 'theta', 'psi'))
    config = json.loads((default_flight['out'] / 'config.json').read_text())
    assert config['controller']['feedback'] == 'mlnn'
    assert config['run']['observers'] == list(OBSERVERS)


def test_bag_records_the_weights_hash_and_observer_health(default_flight):
    msgs, _ = read_bag_rosbags(default_flight['out'] / 'flight')
    assert [m.data for _, m in msgs[T.FEEDBACK]] == ['mlnn']
    from mcap.reader import make_reader
    path = next((default_flight['out'] / 'flight').glob('*.mcap'))
    with open(path, 'rb') as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    config = json.loads(meta['quad_run']['config'])['config']
    for name in ('mlnn', 'shlnn'):
        assert config[name]['weights_sha256'] == file_sha256(shipped_path())
    health = {}
    for _, array in msgs[T.DIAGNOSTICS]:
        for status in array.status:
            if status.name in ('mlnn: health', 'shlnn: health'):
                health.setdefault(status.name, []).append({kv.key: kv.value for kv in status.values})
    for name in ('mlnn: health', 'shlnn: health'):
        assert len(health[name]) >= 99, name          # once per simulated second
        last = health[name][-1]
        assert {'projections', 'output_clamps', 'nan_resets'} <= set(last)
        assert float(last['nan_resets']) == 0


@pytest.mark.parametrize('name', ['shlnn', 'ekf', 'smo'])
def test_each_observer_can_feed_the_controller(feedback_flights, name):
    score = feedback_flights[name]['score']
    assert score['outcome'] == 'completed', score
    assert score['feedback'] == name
    assert set(score['mse']) == set(OBSERVERS) | {'measurement'}
    assert score['steps'] == int(SHORT_S * 200)
    tracking = score['tracking_rmse']       # measured over [10, 20] s: 0.3 (ekf) to 2.1 m (shlnn)
    assert np.sqrt(tracking['x'] ** 2 + tracking['y'] ** 2 + tracking['z'] ** 2) < 5.0, tracking


def test_no_process_left_behind(default_flight, feedback_flights):
    for flight in [default_flight, *feedback_flights.values()]:
        assert leftover_pids(flight['out']) == []
