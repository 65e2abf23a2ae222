"""Injected faults as configuration (quad_msgs_py.faults) and the container's callback watch
(quad_msgs_py.callbacks): the ROS-free rules."""
import io

import numpy as np
import pytest

from quad_msgs_py import callbacks
from quad_msgs_py import faults as F

NODES = ['recorder', 'smo', 'controller', 'plant']


def test_a_schedule_is_checked_against_the_run():
    faults = F.parse_schedule([{'node': 'smo', 'at_s': 6, 'kind': 'silent'},
                               {'node': 'controller', 'at_s': 1.5, 'kind': 'stall',
                                'for_s': 0.25}], NODES)
    assert faults == [F.Fault('smo', 'silent', 6.0), F.Fault('controller', 'stall', 1.5, 0.25)]
    assert F.parse_schedule([], NODES) == [] and F.parse_schedule(None, NODES) == []


@pytest.mark.parametrize('bad, words', [
    ({'node': 'smx', 'at_s': 1, 'kind': 'silent'}, "'smx' is no node of this run"),
    ({'node': 'smo', 'at_s': 1, 'kind': 'crash'}, "unknown fault kind 'crash'"),
    ({'node': 'recorder', 'at_s': 1, 'kind': 'nan'}, 'publishes none'),
    ({'node': 'smo', 'at_s': -1, 'kind': 'silent'}, 'at_s must be a finite number >= 0'),
    ({'node': 'smo', 'at_s': 'soon', 'kind': 'silent'}, 'at_s must be'),
    ({'node': 'smo', 'at_s': 1, 'kind': 'silent', 'for_s': 2}, "for_s is the stall's"),
    ({'node': 'smo', 'at_s': 1, 'kind': 'silent', 'when': 2}, "unknown keys ['when']"),
    ('smo silent', 'must be a mapping'),
])
def test_a_bad_schedule_entry_is_named(bad, words):
    with pytest.raises(F.FaultError, match='run.faults') as info:
        F.parse_schedule([bad], NODES)
    assert words in str(info.value)


def test_runtime_requests():
    assert F.parse_request('smo', 'stall:0.5') == F.Fault('smo', 'stall', 0.0, 0.5)
    assert F.parse_request('smo', 'clear').kind == 'clear'
    for bad, words in (('silent:2', 'only a stall'), ('stall:x', 'a number of seconds'),
                       ('stall:-1', 'must be a finite number >= 0'),
                       ('explode', 'unknown fault kind')):
        with pytest.raises(F.FaultError, match=words):
            F.parse_request('smo', bad)


def test_faults_begin_at_the_first_step_at_or_after_their_time_once():
    state = F.FaultState([F.Fault('smo', 'nan', 0.5), F.Fault('smo', 'silent', 0.0)], 200.0)
    assert [f.kind for f in state.due(0)] == ['silent']
    assert state.due(50) == [] and state.due(99) == []
    assert [f.kind for f in state.due(101)] == ['nan']       # a skipped step 100: the next
    assert state.due(102) == [] and state.next_step is None
    state.request(F.parse_request('smo', 'freeze'))
    assert [f.kind for f in state.due(103)] == ['freeze']


def test_apply_and_clear():
    state = F.FaultState([], 200.0)
    state.apply(F.Fault('smo', 'freeze'))
    assert state.silent and state.frozen and not state.nan
    state.apply(F.Fault('smo', 'nan'))
    state.apply(F.Fault('smo', 'clear'))
    assert not (state.silent or state.frozen or state.nan)


def test_nan_payloads_decode_to_the_readers_non_finite_error():
    """Each nan payload is its message with the wire's layout: the decoders (which refuse
    non-finite values) name the NaN; the stamp survives."""
    from quad_msgs_py import convert as C
    from quad_msgs_py import wire as W
    from quad_msgs_py import wire_nan as WN
    stamp = C.stamp_ns(600, 200.0)
    for data, decode, good in [
            (WN.odometry(stamp), W.decode_odometry, W.encode_odometry(np.zeros(12), stamp)),
            (WN.measurement(stamp, np.ones(6)), W.decode_measurement,
             W.encode_measurement(np.zeros(6), stamp, np.ones(6))),
            (WN.rotors(stamp), W.decode_rotors, W.encode_rotors(np.ones(4), np.ones(4), stamp)),
            (WN.control(stamp), W.decode_control, W.encode_control(np.ones(4), stamp))]:
        assert len(data) == len(good) and C.raw_stamp_ns(data) == stamp
        with pytest.raises(C.MessageError, match='finite|nan'):
            decode(data)


def test_the_watch_names_a_blocking_callback_and_its_return():
    """As QuadNode._guarded tells it: a callback that has held the thread beyond
    report_after_s is named (and again every repeat_s), then its return."""
    stream = io.StringIO()
    watch = callbacks.CallbackWatch(report_after_s=1.0, stream=stream, repeat_s=5.0)
    watch.since, watch.node, watch.callback = 100.0, 'smo', 'on_measurement (/quad/measurement)'
    watch.check(now=100.5)
    assert stream.getvalue() == ''                                     # not yet
    watch.check(now=101.5)
    blocked = callbacks.last_blocked(stream.getvalue())
    assert blocked == {'node': 'smo', 'callback': 'on_measurement (/quad/measurement)',
                       'held_s': 1.5}
    watch.check(now=102.0)
    assert stream.getvalue().count('BLOCKED') == 1                     # once per repeat_s
    watch.check(now=106.6)
    assert callbacks.last_blocked(stream.getvalue())['held_s'] == 6.6
    watch.node = None                                                  # it returned
    watch.check(now=107.0)
    assert callbacks.last_blocked(stream.getvalue()) is None
    assert callbacks.last_blocked(stream.getvalue(), now_blocked_only=False)['node'] == 'smo'
    assert 'UNBLOCKED' in stream.getvalue()


def test_a_quick_callback_is_never_reported():
    stream = io.StringIO()
    watch = callbacks.CallbackWatch(report_after_s=1.0, stream=stream)
    watch.since, watch.node, watch.callback = 100.0, 'plant', 'on_tick'
    watch.check(now=100.2)
    watch.node = None
    watch.check(now=100.3)
    assert stream.getvalue() == ''
