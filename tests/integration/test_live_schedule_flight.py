"""Live parameter changes on in-process flights (docs/protocol.md "Live parameter changes"):
a 12 s case-A flight, the SMO feeding, its k2 changed at 6 s. The change is one `param`
event at its step, score.json splits the flight there, the commands are the unchanged
flight's up to the change and not after it, and the bag re-flown with the schedule it
records (quad_bringup.evaluate.rerun) gives its /quad/control bit for bit. The same for a
change of the controller's gains."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.diagnostics import parse_event
from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_bringup.evaluate.rerun import compare_commands, rerun, schedule_of
from quad_bringup.evaluate.flightdata import FlightData
from quad_bringup.evaluate.score import score_bag
from quad_bringup.record.bag import open_bag

RATE = 200.0
DURATION_S = 12.0
K = 1200                                   # 6 s
N = 2400
K2 = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]       # (the default: 0.5 each)
KP = [0.02, 0.004, 5.25, 0.025, 0.025, 0.0002]   # (x, y doubled)


@pytest.fixture(scope='module')
def cfg():
    return resolve(None, ['run.observers=[smo,ekf]', 'controller.feedback=smo'], case='A',
                   duration_s=DURATION_S)


@pytest.fixture(scope='module')
def unchanged(cfg):
    return fly(copy.deepcopy(cfg))


@pytest.fixture(scope='module')
def flights(cfg, tmp_path_factory):
    """{'smo': (bag, record), 'controller': (bag, record)}: the flight with the change."""
    out = tmp_path_factory.mktemp('live')
    return {node: (out / node / 'flight',
                   fly(copy.deepcopy(cfg), out / node / 'flight', schedule=[(K, node, changes)]))
            for node, changes in (('smo', {'k2': K2}), ('controller', {'kp': KP}))}


@pytest.mark.parametrize('node, changes', [('smo', {'k2': K2}), ('controller', {'kp': KP})])
def test_the_change_is_one_param_event_and_splits_the_score(flights, node, changes):
    bag, record = flights[node]
    assert record.outcome == 'completed' and len(record.t) == N
    detail = f'from step {K}: ' + ('{"k2": [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]}' if node == 'smo'
                                   else '{"kp": [0.02, 0.004, 5.25, 0.025, 0.025, 0.0002]}')
    assert record.events == [(K, node, 'param', detail)]
    diagnostics = [parse_event(status) for _, _, _, msg in open_bag(bag).messages([T.DIAGNOSTICS])
                   for status in _statuses(msg)]
    assert diagnostics == [{'t': 6.0, 't_ns': C.stamp_ns(K, RATE), 'kind': 'param',
                            'detail': detail, 'node': node}]
    score = score_bag(bag)
    assert score['events'] == [{'t': 6.0, 'kind': 'param', 'detail': detail}]
    assert 'problems' not in score
    first, second = score['segments']
    assert (first['from_step'], first['to_step'], first['from_s'], first['to_s']) == (
        0, K, 0.0, 6.0)
    assert (second['from_step'], second['to_step'], second['from_s'], second['to_s']) == (
        K, N, 6.0, 12.0)
    assert first['changes'] == []
    assert second['changes'] == [{'node': node, 'step': K, 'changes': changes}]
    for seg in (first, second):
        assert set(seg['mse']) == {'smo', 'ekf', 'measurement'}
        assert all(row['n'] == seg['to_step'] - seg['from_step'] for row in seg['mse'].values())
    # the tracking window (10 s to the end) lies in the second segment
    assert first['tracking_rmse'] == {} and second['tracking_rmse'] == score['tracking_rmse']


def _statuses(data):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, DiagnosticArray).status


@pytest.mark.parametrize('node', ['smo', 'controller'])
def test_the_commands_change_from_the_step_of_the_change(flights, unchanged, node):
    bag, record = flights[node]
    before = slice(0, K)
    assert np.array_equal(record.control[before], unchanged.control[before])
    assert np.array_equal(record.truth[before], unchanged.truth[before])
    assert not np.array_equal(record.control[K:], unchanged.control[K:])
    diff = compare_commands(bag, unchanged)          # the bag against the unchanged flight
    assert diff['compared'] == N and diff['first_diff_step'] == K
    assert diff['max_abs_diff'] > 1e-3
    assert diff['max_abs_diff'] == np.abs(record.control - unchanged.control).max()


@pytest.mark.parametrize('node', ['smo', 'controller'])
def test_rerun_reproduces_the_bags_commands_bit_for_bit(flights, tmp_path, node):
    bag, record = flights[node]
    assert schedule_of(bag) == [(K, node, {'k2': K2} if node == 'smo' else {'kp': KP})]
    again = rerun(bag, tmp_path / 'flight')
    assert compare_commands(bag, again) == {
        'compared': N, 'max_abs_diff': 0.0,
        'max_abs_diff_per_control': {'U1': 0.0, 'U2': 0.0, 'U3': 0.0, 'U4': 0.0},
        'first_diff_step': None, 'bag_steps': N, 'rerun_steps': N}
    assert again.events == record.events
    for name in ('truth', 'control', 'rotor_cmd'):
        assert np.array_equal(getattr(again, name), getattr(record, name)), name
    # the re-run's bag: the same messages (diagnostics compared decoded: rclpy's serializer
    # leaves their alignment padding unset), so the same score
    ours, theirs = open_bag(bag), open_bag(tmp_path / 'flight')
    assert ours.metadata('quad_run') == theirs.metadata('quad_run')
    a, b = list(ours.messages(sorted(ours.topics))), list(theirs.messages(sorted(theirs.topics)))
    assert len(a) == len(b)
    for (ta, _, la, da), (tb, _, lb, db) in zip(a, b):
        assert (ta, la) == (tb, lb)
        if ta == T.DIAGNOSTICS:
            assert ([parse_event(s) for s in _statuses(da)]
                    == [parse_event(s) for s in _statuses(db)])
        else:
            assert da == db, (ta, la)
    assert score_bag(bag) == score_bag(tmp_path / 'flight')
    assert compare_commands(bag, FlightData(tmp_path / 'flight'))['max_abs_diff'] == 0.0


def test_quad_replay_warns_that_it_replays_without_the_live_changes(flights, tmp_path, capsys):
    from quad_bringup.cli.replay import warn_live_changes
    warn_live_changes(flights['smo'][0])
    err = capsys.readouterr().err
    assert 'live parameter changes (smo at step 1200)' in err and 'without them' in err
    plain = tmp_path / 'plain'
    fly(resolve(None, ['run.observers=[smo,ekf]', 'controller.feedback=smo'], case='A',
                duration_s=1.0), plain)
    warn_live_changes(plain)
    assert capsys.readouterr().err == ''
