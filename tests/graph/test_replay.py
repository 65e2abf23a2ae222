"""Bags as the record: replay reproduces the estimates, both engines give the same scores."""
from __future__ import annotations

import json

import numpy as np
import pytest

from graphutil import fly, leftover_pids, quad, read_bag_rosbags

from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

OBSERVERS = 'mlnn,ekf,smo'
DURATION = '10'


@pytest.fixture(scope='module')
def source(tmp_path_factory):
    return fly(tmp_path_factory.mktemp('source') / 'run', '--duration', DURATION,
               '--observers', OBSERVERS, '--feedback', 'mlnn')


def _odometry_fields(msg):
    p, t = msg.pose, msg.twist
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
            msg.child_frame_id, p.pose.position.x, p.pose.position.y, p.pose.position.z,
            p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
            p.pose.orientation.w, tuple(p.covariance), t.twist.linear.x, t.twist.linear.y,
            t.twist.linear.z, t.twist.angular.x, t.twist.angular.y, t.twist.angular.z,
            tuple(t.covariance))


def test_replaying_the_observers_that_flew_reproduces_their_estimates(source, tmp_path):
    assert source['score']['events'] == [], 'the source must be a clean lockstep flight'
    out = tmp_path / 'replay'
    proc = quad('replay', source['out'] / 'flight', '--observers', OBSERVERS, '--out', out,
                '--quiet')
    assert proc.returncode == 0, proc.stderr[-3000:]
    flown, _ = read_bag_rosbags(source['out'] / 'flight')
    replayed, _ = read_bag_rosbags(out / 'flight')
    for name in OBSERVERS.split(','):
        topic = T.estimate_topic(name)
        a = [_odometry_fields(m) for _, m in flown[topic]]
        b = [_odometry_fields(m) for _, m in replayed[topic]]
        assert len(a) == len(b) == 2000, (name, len(a), len(b))
        assert a == b, f'{name}: replayed estimates differ from the flown ones'
    # the replay bag carries the source truth, byte for byte, and scores on its own
    assert [_odometry_fields(m) for _, m in flown[T.TRUTH]] == \
        [_odometry_fields(m) for _, m in replayed[T.TRUTH]]
    score = json.loads((out / 'score.json').read_text())
    assert set(score['mse']) == set(OBSERVERS.split(',')) | {'measurement'}
    assert score['mse'] == source['score']['mse']
    assert leftover_pids(out) == []


def test_replay_into_a_retuned_observer_changes_only_that_observer(source, tmp_path):
    out = tmp_path / 'retuned'
    proc = quad('replay', source['out'] / 'flight', '--observers', 'smo,ekf', '--out', out,
                '--set', 'smo.k2=[2.0,2.0,2.0,2.0,2.0,2.0]', '--quiet')
    assert proc.returncode == 0, proc.stderr[-3000:]
    score = json.loads((out / 'score.json').read_text())
    assert score['mse']['ekf'] == source['score']['mse']['ekf']
    assert score['mse']['smo'] != source['score']['mse']['smo']
    assert score['mse']['measurement'] == source['score']['mse']['measurement']


def test_replay_of_a_non_bag_is_a_clear_error(tmp_path):
    bogus = tmp_path / 'not-a-bag'
    bogus.mkdir()
    proc = quad('replay', bogus, '--out', tmp_path / 'r', check=False)
    assert proc.returncode == 1
    assert 'quad replay:' in proc.stderr and 'Traceback' not in proc.stderr


def test_graph_and_inprocess_engines_give_identical_scores(source, tmp_path):
    out = tmp_path / 'sweep'
    proc = quad('sweep', '--cases', 'A', '--seeds', '1', '--feedback', 'mlnn', '--observers',
                OBSERVERS, '--duration', DURATION, '--engine', 'inprocess', '--workers', '1',
                '--out', out, '--quiet')
    assert proc.returncode == 0, proc.stderr[-3000:]
    inprocess = json.loads((out / 'A-1-mlnn' / 'score.json').read_text())
    graph = source['score']
    for key in ('mse', 'tracking_rmse', 'control', 'events', 'outcome', 'steps'):
        assert inprocess[key] == graph[key], key
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['runs'] == {'A-1-mlnn': 'completed'}


def test_sweep_on_an_existing_scheduler_keeps_every_run_folder(tmp_path):
    """`--scheduler ADDRESS`: a cluster the user started (here a LocalCluster on 127.0.0.1);
    the workers return the run folders' files, the client writes them."""
    from distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None) as cluster:
        out = tmp_path / 'sweep'
        proc = quad('sweep', '--cases', 'A', '--seeds', '1,2', '--feedback', 'smo',
                    '--observers', 'smo', '--duration', '2', '--engine', 'inprocess',
                    '--scheduler', cluster.scheduler_address, '--out', out, '--quiet')
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ('A-1-smo', 'A-2-smo'):
        score = json.loads((out / name / 'score.json').read_text())
        assert score['seed'] == int(name.split('-')[1]) and score['steps'] == 400
        assert (out / name / 'flight' / 'metadata.yaml').is_file()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['runs'] == {'A-1-smo': 'completed', 'A-2-smo': 'completed'}
    assert summary['mse']['A']['smo']['x']['n'] == 2
    assert '| x' in (out / 'table.md').read_text()
