"""The lockstep barrier (quad_plant.barrier.LockstepBarrier) without ROS: a fake clock, plain
calls (docs/protocol.md "Lockstep", "Observers in flight")."""
from __future__ import annotations

import subprocess
import sys

import pytest

from quad_plant.barrier import CONTROLLER, RECORDER, LockstepBarrier

TIMEOUT_S = 2.0
STARTUP_S = 30.0
WINDOW = 3


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock():
    return FakeClock()


def make(clock, observers=('ekf', 'smo')):
    return LockstepBarrier(list(observers), TIMEOUT_S, STARTUP_S, WINDOW, clock=clock)


def deliver_all(barrier, k, observers=('ekf', 'smo'), recorder=None):
    barrier.delivered(CONTROLLER, k)
    for name in observers:
        assert barrier.delivered(name, k)
    if recorder is not None:
        assert barrier.recorder_progress(recorder)


def running(clock, steps=1):
    """A barrier past its start-up: every participant delivered steps 0..steps-1, step
    `steps` just published."""
    barrier = make(clock)
    barrier.start()
    for k in range(steps):
        barrier.published(k)
        deliver_all(barrier, k, recorder=k)
        assert barrier.missing() == []
    barrier.published(steps)
    return barrier


def test_a_step_needs_the_command_every_estimate_and_the_recorder_within_its_window(clock):
    barrier = make(clock)
    barrier.start()
    barrier.published(0)
    assert barrier.missing() == [CONTROLLER, 'ekf', 'smo']    # the recorder may lag 3 steps
    barrier.delivered('smo', 0)
    assert barrier.missing() == [CONTROLLER, 'ekf']
    barrier.delivered(CONTROLLER, 1)                          # a command for another step
    assert barrier.missing() == [CONTROLLER, 'ekf']
    barrier.delivered(CONTROLLER, 0)
    barrier.delivered('ekf', 0)
    assert barrier.missing() == []
    for k in range(1, WINDOW):
        barrier.published(k)
        deliver_all(barrier, k)
        assert barrier.missing() == []
    barrier.published(WINDOW)
    deliver_all(barrier, WINDOW)
    assert barrier.missing() == [RECORDER]                    # progress -1 < 3 - 3
    assert barrier.recorder_progress(0)
    assert barrier.missing() == []
    assert barrier.recorder_progress(0)                       # not backwards: still fine
    assert barrier.recorder_step == 0


def test_a_step_not_yet_published_is_refused(clock):
    barrier = running(clock, steps=2)
    assert not barrier.delivered('ekf', 3)
    assert not barrier.recorder_progress(3)
    assert barrier.observer_step['ekf'] == 1 and barrier.recorder_step == 1
    # a command is kept for its step (the node reports nothing), and counts when it comes
    assert barrier.delivered(CONTROLLER, 3)
    deliver_all(barrier, 2, recorder=2)
    barrier.published(3)
    for name in ('ekf', 'smo'):
        barrier.delivered(name, 3)
    assert barrier.missing() == []


def test_a_command_off_the_step_grid_counts_for_no_step_but_ends_start_up(clock):
    barrier = make(clock)
    barrier.start()
    barrier.published(0)
    barrier.delivered(CONTROLLER, None)
    assert CONTROLLER in barrier.missing()
    assert CONTROLLER not in barrier.first_due
    clock.now += TIMEOUT_S + 0.1                 # silence now, not start-up
    assert [who for who, _ in barrier.check()] == [CONTROLLER]    # the others: start-up


def test_a_silent_participant_is_dropped_after_the_timeout(clock):
    barrier = running(clock, steps=2)
    deliver_all(barrier, 2, observers=('smo',), recorder=2)
    assert barrier.missing() == ['ekf']
    clock.now += TIMEOUT_S                       # not yet: strictly more than timeout_s
    assert barrier.check() == []
    clock.now += 0.01
    assert barrier.check() == [('ekf', 'ekf silent for 2.0 s at step 2; no longer waiting '
                                       'for it')]
    assert barrier.timeouts == 1
    assert barrier.missing() == [] and 'ekf' not in barrier.observers
    # its later estimates are harmless; the others are still waited for
    barrier.published(3)
    barrier.delivered('ekf', 3)
    assert barrier.missing() == [CONTROLLER, 'smo']
    # silence counts from the publication of the step (and from the last drop)
    clock.now += TIMEOUT_S + 0.01
    assert sorted(who for who, _ in barrier.check()) == [CONTROLLER, 'smo']
    assert barrier.timeouts == 3 and not barrier.controller
    barrier.published(4)
    assert barrier.missing() == []               # nobody left but the recorder, in its window


def test_explicit_now(clock):
    barrier = running(clock, steps=1)
    assert barrier.check(now=clock.now + TIMEOUT_S + 1)[0][0] == CONTROLLER


def test_a_first_delivery_is_allowed_the_start_up_timeout(clock):
    barrier = make(clock)
    barrier.start()
    clock.now += 1000.0                          # before step 0 is published: not owed yet
    assert barrier.check() == []
    barrier.published(0)
    deliver_all(barrier, 0, observers=('smo',))
    clock.now += TIMEOUT_S + 1                   # silence, but a first delivery: start-up
    assert barrier.check() == []
    clock.now += STARTUP_S - TIMEOUT_S - 1       # exactly startup_timeout_s: not yet
    assert barrier.check() == []
    clock.now += 0.01
    assert barrier.check() == [('ekf', 'ekf delivered nothing within 30.0 s of step 0, its '
                                       'first (run.startup_timeout_s); no longer waiting for it')]
    assert barrier.missing() == [] and barrier.timeouts == 1


def test_after_the_first_delivery_the_ordinary_timeout_applies(clock):
    barrier = running(clock, steps=1)
    assert barrier.first_due == {}
    clock.now += TIMEOUT_S + 0.01
    assert [who for who, _ in barrier.check()] == [CONTROLLER, 'ekf', 'smo']


def test_an_observer_joins_at_k0_and_its_first_estimate_is_start_up(clock):
    barrier = running(clock, steps=5)
    assert barrier.join('lowpass') == 6                      # the next step
    assert barrier.missing() == [CONTROLLER, 'ekf', 'smo']   # not owed at step 5
    deliver_all(barrier, 5, recorder=5)
    clock.now += 1000.0                                      # k0 not yet published
    assert barrier.check() == []
    barrier.published(6)
    assert barrier.missing() == [CONTROLLER, 'ekf', 'smo', 'lowpass']
    deliver_all(barrier, 6)
    clock.now += TIMEOUT_S + 1
    assert barrier.check() == []                             # start-up, not silence
    assert barrier.delivered('lowpass', 6)
    assert barrier.missing() == [] and 'lowpass' not in barrier.first_due
    barrier.published(7)
    deliver_all(barrier, 7)
    clock.now += TIMEOUT_S + 0.01
    assert barrier.check() == [('lowpass', 'lowpass silent for 2.0 s at step 7; no longer '
                                           'waiting for it')]


def test_join_at_an_explicit_k0(clock):
    barrier = running(clock, steps=2)
    assert barrier.join('lowpass', 9) == 9
    for k in range(2, 9):
        deliver_all(barrier, k, recorder=k)
        assert barrier.missing() == [], k
        clock.now += STARTUP_S                   # its start-up counts from step 9, not before
        barrier.published(k + 1)
    assert barrier.missing() == [CONTROLLER, 'ekf', 'smo', 'lowpass']
    deliver_all(barrier, 9)
    clock.now += STARTUP_S - 1
    assert barrier.check() == []


def test_after_a_drop_the_others_silence_counts_again(clock):
    barrier = make(clock)
    barrier.start()
    barrier.published(0)
    t0 = clock.now
    for k in range(WINDOW + 2):                  # the recorder says nothing: start-up
        deliver_all(barrier, k, observers=('ekf', 'smo') if k <= WINDOW else ('smo',))
        if k <= WINDOW:
            barrier.published(k + 1)
    assert barrier.missing() == ['ekf', RECORDER]
    clock.now = t0 + TIMEOUT_S + 0.01
    assert [who for who, _ in barrier.check()] == ['ekf']
    assert barrier.recorder_progress(0)          # its first delivery, still behind the window
    assert barrier.missing() == [RECORDER]
    clock.now += TIMEOUT_S - 0.5                 # silent 1.5 s since the drop (3.5 s in all)
    assert barrier.check() == []
    clock.now += 0.51
    assert [who for who, _ in barrier.check()] == [RECORDER]


def test_an_observer_that_leaves_is_no_longer_waited_for(clock):
    barrier = running(clock, steps=3)
    deliver_all(barrier, 3, observers=('ekf',), recorder=3)
    assert barrier.missing() == ['smo']
    assert barrier.leave('smo') == 3                         # left after step 3
    assert barrier.missing() == []
    barrier.published(4)
    clock.now += 100.0
    assert [who for who, _ in barrier.check()] == [CONTROLLER, 'ekf']   # never smo


def test_leaving_during_start_up_clears_its_allowance(clock):
    barrier = running(clock, steps=1)
    barrier.join('lowpass')
    barrier.leave('lowpass')
    assert 'lowpass' not in barrier.first_due and 'lowpass' not in barrier.observers


def test_drop_takes_a_participant_out_without_an_event(clock):
    barrier = make(clock)
    barrier.drop(CONTROLLER)                                 # the replay player
    barrier.start()
    barrier.published(0)
    assert barrier.missing() == ['ekf', 'smo']
    barrier.drop(RECORDER)
    barrier.drop('ekf')
    assert barrier.missing() == ['smo'] and barrier.timeouts == 0


def test_the_barrier_imports_no_ros():
    code = ('import sys, quad_plant.barrier; '
            'print(sorted(m for m in sys.modules if "rclpy" in m or m.endswith("_msgs")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '[]'
