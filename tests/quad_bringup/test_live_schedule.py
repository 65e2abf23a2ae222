"""Live parameter changes without the graph (docs/protocol.md "Live parameter changes"): the
in-process engine's schedule checked and refused as the graph's nodes would refuse it, the
`param` events read back as a schedule, and score.json's `segments` on short in-process
flights (2 s, the SMO alone). The 12 s flights (the change mattered, a re-run bit for bit):
tests/integration/test_live_schedule_flight.py."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from quad_msgs_py import convert as C
from quad_msgs_py.parameters import param_detail
from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import ScheduleError, check_schedule, fly
from quad_bringup.evaluate.rerun import schedule_of
from quad_bringup.evaluate.flightdata import FlightData
from quad_bringup.evaluate.score import (
    format_table,
    live_changes,
    score_bag,
    score_flight,
    score_received,
)
from quad_bringup.evaluate.summary import summarise

RATE = 200.0
K2 = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]


@pytest.fixture(scope='module')
def cfg():
    """2 s (400 steps), the SMO feeding, the MLNN beside it (its read-only keys)."""
    return resolve(None, ['run.observers=[smo,mlnn]', 'controller.feedback=smo'],
                   duration_s=2.0)


@pytest.fixture(scope='module')
def smo_cfg():
    return resolve(None, ['run.observers=[smo]', 'controller.feedback=smo'], duration_s=2.0)


@pytest.fixture(scope='module')
def changed(smo_cfg, tmp_path_factory):
    """A 2 s flight with the SMO's k2 changed from step 200 (1 s): its bag and record, and
    the same flight received in memory."""
    bag = tmp_path_factory.mktemp('live') / 'flight'
    received = FlightData.receiving(smo_cfg)
    record = fly(copy.deepcopy(smo_cfg), bag, on_message=received.add_message,
                 schedule=[(200, 'smo', {'k2': [1, 1, 1, 1, 1, 1]})])
    return bag, record, received


# ------------------------------------------------------------------------ the schedule

def test_check_schedule_converts_to_the_parameter_types_and_sorts(cfg):
    schedule = [(np.int64(300), 'controller', {'kp': [0, 0.002, 5, 0, 0, 0]}),
                (100, 'smo', {'k2': [1, 1, 1, 1, 1, 1], 'boundary_layer': [0.3] * 6}),
                (100, 'mlnn', {'xi': 2, 'adapt': False})]
    assert check_schedule(cfg, schedule) == [
        (100, 'smo', {'k2': K2, 'boundary_layer': [0.3] * 6}),
        (100, 'mlnn', {'xi': 2.0, 'adapt': False}),
        (300, 'controller', {'kp': [0.0, 0.002, 5.0, 0.0, 0.0, 0.0]})]
    # nested or dotted names: the section's nested keys either way
    assert check_schedule(cfg, [(0, 'smo', {'k2': K2})]) == [(0, 'smo', {'k2': K2})]
    assert check_schedule(cfg, []) == []


@pytest.mark.parametrize('entry, message', [
    ((100, 'nobody', {'k2': K2}), r"'nobody' takes no live changes \(no such node in this run\)"),
    ((100, 'plant', {'k2': K2}), r"'plant' takes no live changes \(its parameters are read-only\)"),
    ((100, 'truth', {'k2': K2}), r"'truth' takes no live changes"),
    ((100, 'smo', {'k2': [-1.0] * 6}),
     r'refused: smo\.k2 must be 6 numbers \(finite, non-negative\)'),
    ((100, 'smo', {'k2': [1.0] * 5}), r'refused: smo\.k2 must be 6 numbers'),
    ((100, 'mlnn', {'hidden_sizes': [10, 15, 20, 15]}),
     r'refused: mlnn: hidden_sizes cannot change in flight \(live keys: observer_poles'),
    ((100, 'mlnn', {'weights': 'none'}), r'refused: mlnn: weights cannot change in flight'),
    ((100, 'controller', {'attitude_ref_filter_hz': 3.0}),
     r'refused: controller: attitude_ref_filter_hz cannot change in flight'),
    ((100, 'controller', {'boundary_layer': [0.0] * 6}),
     r'refused: controller\.boundary_layer must be positive'),
    ((100, 'controller', {'feedback': 'mlnn'}), r'a switch \(`quad switch`\)'),
    ((400, 'smo', {'k2': K2}), r'step 400 is outside the flight \(steps 0 to 399'),
    ((-1, 'smo', {'k2': K2}), r'step -1 is outside the flight'),
    ((1.5, 'smo', {'k2': K2}), r'the step must be an integer, got 1\.5'),
    ((True, 'smo', {'k2': K2}), r'the step must be an integer'),
    ((100, 'smo', {'k3': K2}), r'smo\.k3 is not a parameter of smo \(its own: l1, l2'),
    ((100, 'smo', {'k2': 'fast'}), r'smo\.k2 is a double array: give a non-empty list'),
    ((100, 'smo', {'k2': [1.0, 'a', 1.0, 1.0, 1.0, 1.0]}), r'smo\.k2\[1\] is a double'),
    ((100, 'smo', {'k2': [float('nan')] * 6}), r'smo\.k2\[0\] is a double, got nan'),
    ((100, 'mlnn', {'adapt': 1}), r'mlnn\.adapt is a bool, got 1'),
    ((100, 'smo', {}), r'changes must be a non-empty mapping'),
    ((100, 'smo'), r'expected \(step, node, changes\)'),
])
def test_a_bad_schedule_is_refused_before_flying(cfg, tmp_path, entry, message):
    with pytest.raises(ScheduleError, match=message):
        check_schedule(cfg, [entry])
    with pytest.raises(ValueError, match=message):          # (a ScheduleError)
        fly(copy.deepcopy(cfg), tmp_path / 'flight', schedule=[(0, 'smo', {'k2': K2}), entry])
    assert not (tmp_path / 'flight').exists()               # nothing flew


def test_entries_are_checked_in_step_order_after_the_ones_before(cfg):
    """Each node's changes are tried on one fresh core in step order: a change is valid or
    not after the earlier ones (here the later one is fine, the earlier one is not)."""
    good = (300, 'smo', {'k2': K2})
    with pytest.raises(ScheduleError, match=r'schedule entry 1 \(step 100'):
        check_schedule(cfg, [good, (100, 'smo', {'l1': [-1.0] * 6})])


def test_the_callers_configuration_is_left_as_it_was(smo_cfg, changed):
    before = copy.deepcopy(smo_cfg)
    fly(smo_cfg, schedule=[(10, 'smo', {'k2': K2}), (10, 'controller', {'ks': [1.0] * 6})])
    assert smo_cfg == before
    # the bag's quad_run is the configuration at the start
    bag, _, _ = changed
    assert FlightData(bag).run['config'] == json.loads(json.dumps(smo_cfg))


# -------------------------------------------------------------- events, schedule, segments

def test_the_change_is_one_param_event_in_the_bag_and_the_record(changed):
    bag, record, _ = changed
    detail = 'from step 200: {"k2": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]}'
    assert detail == param_detail(200, {'k2': K2})
    assert record.events == [(200, 'smo', 'param', detail)]
    assert FlightData(bag).events == [{'t': 1.0, 't_ns': C.stamp_ns(200, RATE), 'kind': 'param',
                                       'detail': detail, 'node': 'smo'}]
    assert schedule_of(bag) == [(200, 'smo', {'k2': K2})]


def test_segments_split_the_flight_at_the_change(changed):
    bag, _, received = changed
    data = FlightData(bag)
    score = score_flight(data)
    assert score == score_bag(bag) == score_received(received)      # bag or in memory
    assert 'problems' not in score
    first, second = score['segments']
    assert {k: first[k] for k in ('from_step', 'to_step', 'from_s', 'to_s', 'changes')} == {
        'from_step': 0, 'to_step': 200, 'from_s': 0.0, 'to_s': 1.0, 'changes': []}
    assert {k: second[k] for k in ('from_step', 'to_step', 'from_s', 'to_s', 'changes')} == {
        'from_step': 200, 'to_step': 400, 'from_s': 1.0, 'to_s': 2.0,
        'changes': [{'node': 'smo', 'step': 200, 'changes': {'k2': K2}}]}
    # each segment's rows are the whole flight's rows over its steps
    for seg in (first, second):
        window = (seg['from_s'], C.stamp_ns(seg['to_step'] - 1, RATE) / 1e9)
        assert seg['mse'] == score_flight(data, window)['mse']
        assert seg['mse']['smo']['n'] == seg['to_step'] - seg['from_step']
        assert seg['tracking_rmse'] == {}        # (the tracking window starts at 10 s)
    table = format_table(score)
    assert 'Per segment (live changes)' in table
    assert '[1.000, 2.000) s, steps 200-399: smo {"k2": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]}' in table
    # a summary ignores them
    plain = {k: v for k, v in score.items() if k != 'segments'}
    assert summarise([score]) == summarise([plain])


def test_a_window_restricts_the_segments_rows(changed):
    bag, _, _ = changed
    score = score_bag(bag, (0.5, 1.5))
    first, second = score['segments']
    assert (first['mse']['smo']['t_start'], first['mse']['smo']['t_end']) == (0.5, 0.995)
    assert (second['mse']['smo']['t_start'], second['mse']['smo']['t_end']) == (1.0, 1.5)
    # the whole flight's tracking window is the --window: the segments split it
    assert first['tracking_rmse']['window'] == [0.5, 0.995]
    assert second['tracking_rmse']['window'] == [1.0, 1.5]


def test_no_param_event_no_segments(smo_cfg, tmp_path):
    fly(copy.deepcopy(smo_cfg), tmp_path / 'flight')
    score = score_bag(tmp_path / 'flight')
    assert 'segments' not in score and 'problems' not in score
    assert 'Per segment' not in format_table(score)
    assert schedule_of(tmp_path / 'flight') == []


def test_changes_at_step_0_and_several_at_one_step(smo_cfg, tmp_path):
    schedule = [(300, 'controller', {'ks': [3.0] * 6}), (0, 'smo', {'k2': K2}),
                (300, 'smo', {'k1': [0.4] * 6})]
    record = fly(copy.deepcopy(smo_cfg), tmp_path / 'flight', schedule=schedule)
    assert [(k, node) for k, node, kind, _ in record.events] == [
        (0, 'smo'), (300, 'smo'), (300, 'controller')]
    assert schedule_of(tmp_path / 'flight') == [
        (0, 'smo', {'k2': K2}), (300, 'controller', {'ks': [3.0] * 6}),
        (300, 'smo', {'k1': [0.4] * 6})]
    segments = score_bag(tmp_path / 'flight')['segments']
    assert [(s['from_step'], s['to_step']) for s in segments] == [(0, 300), (300, 400)]
    assert [[c['node'] for c in s['changes']] for s in segments] == [
        ['smo'], ['controller', 'smo']]


def test_unreadable_or_late_param_events_are_problems(changed):
    bag, _, _ = changed
    data = FlightData(bag)
    data.events.append({'t': 1.5, 't_ns': 1_500_000_000, 'kind': 'param',
                        'detail': 'k2 changed', 'node': 'smo'})
    data.events.append({'t': 9.0, 't_ns': 9_000_000_000, 'kind': 'param',
                        'detail': param_detail(1800, {'k2': K2}), 'node': 'smo'})
    score = score_flight(data)
    assert [(s['from_step'], s['to_step']) for s in score['segments']] == [(0, 200), (200, 400)]
    assert any("param event of smo at t = 1.500 s not read: not a param event detail: "
               "'k2 changed'" in p for p in score['problems'])
    assert any('live change of smo from step 1800, after the flight\'s last step 399: in no '
               'segment' in p for p in score['problems'])
    changes, problems = live_changes(data.events)
    assert [c['step'] for c in changes] == [200, 1800] and len(problems) == 1
