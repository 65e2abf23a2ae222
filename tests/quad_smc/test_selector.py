"""Which observer feeds the controller (quad_smc.selector.FeedbackSelector) without ROS: a fake
clock, plain calls (docs/protocol.md "Switching", "Fallback")."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from quad_smc.selector import Compute, Event, FeedbackSelector

TIMEOUT_S = 1.0


class FakeClock:
    def __init__(self):
        self.now = 50.0

    def __call__(self):
        return self.now


def stamp_of(k):
    return k * 5_000_000            # 200 Hz, in ns


@pytest.fixture
def clock():
    return FakeClock()


def make(clock, feedback='mlnn', observers=('mlnn', 'shlnn', 'ekf', 'smo'), order=('ekf', 'smo')):
    return FeedbackSelector(feedback, list(observers), list(order), TIMEOUT_S, stamp_of=stamp_of,
                            clock=clock)


def x(value):
    return np.full(12, float(value))


def offer(sel, name, k, value=None):
    return sel.offer(name, k, stamp_of(k), x(k if value is None else value))


def decisions(sel, decode=None):
    out = []
    while (d := sel.decide() if decode is None else sel.decide(decode)) is not None:
        out.append(d)
    return out


def computed(sel, k, feedback, value=None):
    """Step k computed from `feedback`'s estimate."""
    offer(sel, feedback, k, value)
    [d] = decisions(sel)
    assert isinstance(d, Compute) and d.step == k and d.stamp == stamp_of(k)
    return d


def test_each_step_is_computed_from_the_feedback_observer(clock):
    sel = make(clock)
    assert offer(sel, 'ekf', 0, 7.0) is True
    assert decisions(sel) == []                          # the feedback's estimate is awaited
    assert offer(sel, 'mlnn', 0, 3.0) is True
    [d] = decisions(sel)
    assert d.step == 0 and np.array_equal(d.estimate, x(3.0))
    assert sel.next_step == 1 and decisions(sel) == []


def test_a_switch_request_is_validated(clock):
    sel = make(clock)
    assert sel.request('nope') == ("unknown observer 'nope': the observers of this run are "
                                   "['mlnn', 'shlnn', 'ekf', 'smo']")
    assert sel.request(3).startswith('unknown observer 3')
    assert sel.request('ekf') == ('ekf is not publishing (no estimate from it yet; the '
                                  'controller is at step 0)')
    offer(sel, 'ekf', 0)
    computed(sel, 0, 'mlnn')
    clock.now += 2.5
    assert sel.request('ekf') == ('ekf is not publishing (its latest estimate, for step 0, '
                                  'came 2.5 s ago; the controller is at step 1)')
    assert sel.requested is None
    offer(sel, 'ekf', 1)
    clock.now += TIMEOUT_S                     # publishing: within fallback_timeout_s
    assert sel.refusal('ekf') is None and sel.requested is None     # a check only
    assert sel.request('ekf') is None and sel.requested == ('ekf', 1, 0)


def test_an_estimate_that_comes_after_its_step_was_computed_still_shows_it_publishing(clock):
    """Whichever callback an executor runs first (one container runs every node's in turn),
    an observer whose estimate of step k comes after the controller computed k is
    publishing: a switch to it is accepted, and it is not mistaken for silent."""
    sel = make(clock)
    computed(sel, 0, 'mlnn')
    assert offer(sel, 'ekf', 0) is False                 # not needed: step 0 is computed
    assert sel.refusal('ekf') is None
    clock.now += 2.5
    assert sel.refusal('ekf').startswith('ekf is not publishing (its latest estimate, for '
                                         'step 0, came 2.5 s ago')
    offer(sel, 'ekf', -1)                                # older than its latest: no news
    assert sel.refusal('ekf') is not None


def test_a_switch_takes_effect_at_the_step_boundary_and_the_later_request_wins(clock):
    sel = make(clock)
    for name in ('mlnn', 'ekf', 'smo'):
        offer(sel, name, 0)
    decisions(sel)
    assert sel.request('smo', lag_steps=0) is None
    assert sel.request('ekf', lag_steps=3) is None          # the later one wins
    offer(sel, 'mlnn', 1)                                   # not used any more
    assert sel.feedback == 'mlnn'                           # not before the step boundary
    [switch] = decisions(sel)[:1]
    assert switch == Event('switch', "mlnn -> ekf at step 1: requested while step 1 was "
                           "awaited, 3 steps behind the plant's clock", stamp_of(1), 'ekf')
    assert sel.feedback == 'ekf'
    offer(sel, 'ekf', 1, 9.0)
    [d] = decisions(sel)
    assert d.step == 1 and np.array_equal(d.estimate, x(9.0))
    # a request for the observer already in use changes nothing
    offer(sel, 'ekf', 2)
    assert sel.request('ekf') is None
    assert [type(d) for d in decisions(sel)] == [Compute]


def test_a_switch_without_lag_does_not_mention_it(clock):
    sel = make(clock)
    offer(sel, 'smo', 0)
    sel.request('smo')
    assert decisions(sel)[0].detail == 'mlnn -> smo at step 0: requested while step 0 was awaited'


def test_fallback_on_a_bad_or_non_finite_estimate(clock):
    sel = make(clock)
    offer(sel, 'shlnn', 0)
    offer(sel, 'smo', 0, 5.0)
    offer(sel, 'mlnn', 0, math.nan)                          # non-finite: at once
    fallback, compute = decisions(sel)
    assert fallback == Event('fallback', 'mlnn -> smo at step 0: mlnn published a bad '
                             'estimate for step 0', stamp_of(0), 'smo')
    assert compute.step == 0 and np.array_equal(compute.estimate, x(5.0))
    # the decoder's verdict: None is bad (the caller reported why)
    sel = make(clock)
    for name in ('mlnn', 'ekf'):
        offer(sel, name, 0)
    seen = []

    def decode(name, stamp, payload):
        seen.append(name)
        return None if name == 'mlnn' else payload

    fallback, compute = decisions(sel, decode)
    assert fallback.detail == 'mlnn -> ekf at step 0: mlnn published a bad estimate for step 0'
    assert seen == ['mlnn', 'ekf', 'ekf'] and compute.step == 0


def test_a_bad_estimate_with_nobody_else_waits_for_the_next(clock):
    sel = make(clock)
    offer(sel, 'mlnn', 0, math.nan)
    assert decisions(sel) == [] and sel.feedback == 'mlnn'
    assert not sel.estimates.has('mlnn', stamp_of(0))       # dropped
    offer(sel, 'ekf', 0)
    assert decisions(sel) == []                              # not at once: it waits ...
    clock.now += TIMEOUT_S + 0.05
    assert sel.check().detail == ('mlnn -> ekf at step 0: mlnn delivered no estimate for step '
                                  '0 within 1.0 s of another observer')   # ... for lateness


def test_fallback_when_the_feedback_is_late(clock):
    sel = make(clock)
    computed(sel, 0, 'mlnn')
    assert sel.check() is None                              # nobody has step 1 yet
    offer(sel, 'smo', 1)
    clock.now += TIMEOUT_S                                  # strictly more than the timeout
    assert sel.check() is None
    clock.now += 0.01
    event = sel.check()
    assert event == Event('fallback', 'mlnn -> smo at step 1: mlnn delivered no estimate for '
                          'step 1 within 1.0 s of another observer', stamp_of(1), 'smo')
    [d] = decisions(sel)
    assert d.step == 1 and sel.feedback == 'smo'
    # the lateness clock starts when the first other observer delivers the awaited step
    offer(sel, 'ekf', 2)
    clock.now += 0.9
    offer(sel, 'mlnn', 2)
    clock.now += 0.2
    assert sel.check().detail.startswith('smo -> ekf at step 2')


def test_an_estimate_for_a_later_step_does_not_start_the_lateness_clock(clock):
    sel = make(clock)
    offer(sel, 'ekf', 1)                                    # step 0 is awaited
    clock.now += 1.5
    offer(sel, 'smo', 0)                                    # the wait starts here
    clock.now += 0.5
    assert sel.check() is None
    clock.now += 0.51
    assert sel.check().detail.startswith('mlnn -> smo at step 0')


def test_the_lateness_clock_starts_at_the_step_when_an_estimate_came_early(clock):
    sel = make(clock)
    offer(sel, 'ekf', 1)                                    # ahead of step 0's computation
    clock.now += 5.0
    computed(sel, 0, 'mlnn')
    assert sel.check() is None                              # the wait for step 1 starts now
    clock.now += TIMEOUT_S + 0.01
    assert sel.check().detail.startswith('mlnn -> ekf at step 1')


def test_fallback_order_first_then_the_others(clock):
    sel = make(clock, order=('smo', 'ekf', 'truth'))        # truth does not run: ignored
    assert sel.order == ['smo', 'ekf']
    offer(sel, 'shlnn', 0)
    offer(sel, 'ekf', 0)
    offer(sel, 'mlnn', 0, math.nan)
    assert decisions(sel)[0].feedback == 'ekf'              # smo has no step 0
    sel = make(clock, order=('smo',))
    offer(sel, 'ekf', 0)
    offer(sel, 'shlnn', 0)
    offer(sel, 'mlnn', 0, math.nan)
    assert decisions(sel)[0].feedback == 'shlnn'            # then in the observers' order
    sel = make(clock)
    for name in ('shlnn', 'smo', 'ekf'):
        offer(sel, name, 0)
    clock.now += TIMEOUT_S + 0.01
    assert sel.check().feedback == 'ekf'


def test_fallback_with_nobody_having_the_step_changes_nothing(clock):
    sel = make(clock)
    computed(sel, 0, 'mlnn')
    offer(sel, 'smo', 1, math.nan)                          # non-finite candidates are skipped
    clock.now += TIMEOUT_S + 0.01
    assert sel.check() is None and sel.feedback == 'mlnn'
    assert sel.check() is None                              # the wait restarted
    offer(sel, 'ekf', 1)
    clock.now += TIMEOUT_S + 0.01
    assert sel.check().feedback == 'ekf'


def test_an_observer_that_left_is_no_candidate_and_the_feedback_leaving_falls_back(clock):
    sel = make(clock)
    offer(sel, 'ekf', 0)
    assert sel.leave('ekf') is None                         # not the feedback
    assert 'ekf' not in sel.observers and not sel.estimates.has('ekf', stamp_of(0))
    assert sel.offer('ekf', 0, stamp_of(0), x(0)) is False
    assert sel.request('ekf').startswith("unknown observer 'ekf'")
    assert sel.leave('ekf') is None                         # twice: nothing
    offer(sel, 'shlnn', 0)
    offer(sel, 'smo', 0)
    event = sel.leave('mlnn')
    assert event == Event('fallback', 'mlnn -> smo at step 0: mlnn left the graph', stamp_of(0),
                          'smo')
    assert [type(d) for d in decisions(sel)] == [Compute]


def test_observers_added_in_flight(clock):
    sel = make(clock, observers=('mlnn',))
    assert sel.add('lowpass') is True and sel.add('lowpass') is False
    assert sel.add('mlnn') is False
    offer(sel, 'lowpass', 0)
    assert sel.request('lowpass') is None
    assert decisions(sel)[0].feedback == 'lowpass'


def test_duplicates_late_estimates_and_estimates_far_ahead(clock):
    sel = make(clock)
    computed(sel, 0, 'mlnn')
    assert offer(sel, 'mlnn', 0) == Event('duplicate', 'estimate of mlnn for step 0 after step 0 '
                                          'was computed; ignored', stamp_of(0))
    assert offer(sel, 'ekf', 0) is False                    # not needed: no event
    assert offer(sel, 'ekf', 1) is True
    assert offer(sel, 'ekf', 1) == Event('duplicate', 'second estimate of ekf stamped 5000000 ns '
                                         'ignored', stamp_of(1))
    assert offer(sel, 'ekf', 1 + 256) == Event('bad_input', 'estimate of ekf for step 257, 256 '
                                               'steps ahead of the controller; ignored')
    assert sel.latest_step['ekf'] == 1
    # an observer switched to: its older steps were simply not needed
    sel.request('ekf')
    decisions(sel)
    assert offer(sel, 'ekf', 0) is False


def test_the_selector_imports_no_ros():
    code = ('import sys, quad_smc.selector; '
            'print(sorted(m for m in sys.modules if "rclpy" in m or m.endswith("_msgs")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '[]'


# -- realtime: newest step, deadline and liveliness (docs/protocol.md "Realtime") ----------
def make_rt(clock, feedback='smo', observers=('mlnn', 'shlnn', 'ekf', 'smo'),
            order=('ekf', 'smo', 'shlnn', 'mlnn')):
    return FeedbackSelector(feedback, list(observers), list(order), TIMEOUT_S, stamp_of=stamp_of,
                            clock=clock, realtime=True)


def test_realtime_computes_the_newest_step_and_counts_the_skipped(clock):
    sel = make_rt(clock)
    offer(sel, 'smo', 0)
    [d] = decisions(sel)
    assert (d.step, d.skipped) == (0, 0)
    offer(sel, 'smo', 1)
    offer(sel, 'smo', 2)
    offer(sel, 'smo', 3)
    [d] = decisions(sel)
    assert (d.step, d.skipped) == (3, 2) and d.estimate[0] == 3.0
    assert sel.stale_steps == 2 and sel.next_step == 4
    assert offer(sel, 'smo', 2) is not True          # stale: not held again


def test_realtime_deadline_miss_of_the_feedback_falls_back_to_the_first_healthy_candidate(clock):
    sel = make_rt(clock)
    for k in range(3):
        for name in ('smo', 'ekf', 'mlnn'):
            offer(sel, name, k)
        decisions(sel)
    # the SMO dies after step 2; the others go on; the EKF, first in the order, misses too
    for k in range(3, 7):
        offer(sel, 'ekf', k)
        offer(sel, 'mlnn', k)
    assert decisions(sel) == []
    assert sel.deadline_missed('ekf') is None        # not the feedback: only marked
    event = sel.deadline_missed('smo')
    assert isinstance(event, Event) and event.kind == 'fallback' and event.feedback == 'mlnn'
    assert 'missed its deadline after its estimate for step 2' in event.detail
    [d] = decisions(sel)
    assert (d.step, d.skipped) == (6, 3)
    assert sel.deadline_misses == {'ekf': 1, 'smo': 1}


def test_realtime_deadline_miss_when_everybody_is_silent_changes_nothing(clock):
    sel = make_rt(clock)
    for k in range(3):
        for name in ('smo', 'ekf'):
            offer(sel, name, k)
        decisions(sel)
    # the plant (or this node) stalled: nobody is ahead of the feedback
    assert sel.deadline_missed('smo') is None
    offer(sel, 'ekf', 3)                             # one step ahead: not enough to blame it
    assert sel.deadline_missed('smo') is None
    offer(sel, 'smo', 3)                             # it speaks again: healthy
    [d] = decisions(sel)
    assert d.step == 3 and sel.feedback == 'smo' and 'smo' not in sel.missed


def test_realtime_liveliness_lost_falls_back_once_a_healthy_candidate_is_ahead(clock):
    sel = make_rt(clock, observers=('ekf', 'smo'))
    offer(sel, 'smo', 0)
    for k in (0, 1, 2):
        offer(sel, 'ekf', k)
    decisions(sel)
    event = sel.liveliness('smo', False)             # the EKF is 2 steps ahead: taken at once
    assert event.kind == 'fallback' and event.feedback == 'ekf' and 'lost liveliness' in event.detail
    [d] = decisions(sel)
    assert (d.step, d.skipped) == (2, 1)
    # nobody ahead yet: checked again at each step, taken once a candidate is 2 steps ahead
    sel1 = make_rt(clock, observers=('ekf', 'smo'))
    offer(sel1, 'smo', 0)
    offer(sel1, 'ekf', 0)
    decisions(sel1)
    assert sel1.liveliness('smo', False) is None and sel1.feedback == 'smo'
    offer(sel1, 'ekf', 1)
    assert decisions(sel1) == [] and sel1.feedback == 'smo'
    offer(sel1, 'ekf', 2)
    [event, d] = decisions(sel1)
    assert event.feedback == 'ekf' and d.step == 2
    # a candidate that lost liveliness is not taken
    sel2 = make_rt(clock, observers=('ekf', 'smo', 'mlnn'))
    for name in ('smo', 'ekf', 'mlnn'):
        offer(sel2, name, 0)
    decisions(sel2)
    sel2.liveliness('ekf', False)
    for k in (1, 2):
        offer(sel2, 'ekf', k)
        offer(sel2, 'mlnn', k)
    event = sel2.liveliness('smo', False)
    assert event.feedback == 'mlnn'


def test_realtime_a_lease_lost_while_the_feedback_is_current_changes_nothing(clock):
    """A starved process can lose its lease while its estimates are current (CI, a busy
    2-core machine: the EKF lost it at step 11, in step with the others). No fallback; when
    the lease is regained nothing is pending."""
    sel = make_rt(clock, feedback='ekf', observers=('ekf', 'smo'))
    for k in range(11):
        offer(sel, 'ekf', k)
        offer(sel, 'smo', k)
        decisions(sel)
    assert sel.liveliness('ekf', False) is None
    offer(sel, 'smo', 11)
    offer(sel, 'ekf', 11)                            # it goes on delivering
    [d] = decisions(sel)
    assert d.step == 11 and sel.feedback == 'ekf'
    offer(sel, 'smo', 12)
    offer(sel, 'smo', 13)
    assert sel.liveliness('ekf', True) is None
    assert decisions(sel) == [] and sel.feedback == 'ekf' and sel.feedback_lost is None


def test_realtime_fallback_skips_a_candidate_with_a_bad_estimate(clock):
    sel = make_rt(clock, observers=('ekf', 'smo', 'mlnn'))
    for name in ('smo', 'ekf', 'mlnn'):
        offer(sel, name, 0)
    decisions(sel)
    for k in (1, 2, 3):
        offer(sel, 'ekf', k, value=math.nan if k == 3 else None)
        offer(sel, 'mlnn', k)
    event = sel.deadline_missed('smo')
    assert event.feedback == 'ekf'                   # healthy, first of the order
    again, d = decisions(sel)                        # its newest estimate is not finite
    assert again.kind == 'fallback' and again.feedback == 'mlnn', again
    assert 'ekf published a bad estimate for step 3' in again.detail
    assert d.step == 3 and d.estimate[0] == 3.0


def test_lockstep_ignores_nothing_of_the_above(clock):
    """Lockstep computes every step in order: no skipping."""
    sel = make(clock)
    offer(sel, 'mlnn', 0)
    offer(sel, 'mlnn', 2)
    [d] = decisions(sel)
    assert d.step == 0 and d.skipped == 0
    assert decisions(sel) == []                       # waits for step 1


def test_realtime_fallback_follows_the_order_not_the_freshest(clock):
    """At the deadline the EKF, first of the order, had a hiccup of its own (a step behind
    the SHLNN, not missing its deadline): it is still the one taken."""
    sel = make_rt(clock, observers=('ekf', 'smo', 'shlnn'))
    for name in ('smo', 'ekf', 'shlnn'):
        offer(sel, name, 0)
    decisions(sel)
    offer(sel, 'ekf', 1)
    for k in (1, 2, 3):
        offer(sel, 'shlnn', k)
    event = sel.deadline_missed('smo')
    assert event.feedback == 'ekf', event
    [d] = decisions(sel)
    assert d.step == 1


def smo_dies_after(clock, last: int, grace: int) -> FeedbackSelector:
    """SMO feeding, the EKF beside it; the SMO delivers steps 0..last, the EKF 4 more."""
    sel = FeedbackSelector('smo', ['smo', 'ekf'], ['ekf', 'smo'], TIMEOUT_S, stamp_of=stamp_of,
                           clock=clock, realtime=True, deadline_grace_steps=grace)
    for k in range(last + 1):
        offer(sel, 'smo', k)
        offer(sel, 'ekf', k)
        decisions(sel)
    for k in range(last + 1, last + 5):
        offer(sel, 'ekf', k)
    return sel


def test_realtime_start_up_grace_for_deadlines_not_for_liveliness(clock):
    """The first deadline_grace_steps are start-up: a missed deadline does not fall back
    (the graph's first seconds jitter: measured gaps up to 8 steps), a lost lease does."""
    sel = smo_dies_after(clock, 4, grace=10)
    assert sel.deadline_missed('smo') is None and sel.feedback == 'smo'
    assert sel.liveliness('smo', False).feedback == 'ekf'
    # after the grace, as without it
    assert smo_dies_after(clock, 11, grace=10).deadline_missed('smo').feedback == 'ekf'
