"""Realtime pacing of the plant (quad_plant.pacer) without ROS: a fake clock, plain calls
(docs/protocol.md "Realtime")."""
from __future__ import annotations

import pytest

from quad_plant.pacer import CommandHoldLimit, OverloadMonitor, RealtimePacer

RATE = 200.0
PERIOD = 1.0 / RATE
MAX_CATCH_UP = 10
TICK_DELAY = 0.1 * PERIOD      # a timer tick comes a little after the step's due time


class FakeClock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock():
    return FakeClock()


def started(clock):
    pacer = RealtimePacer(RATE, MAX_CATCH_UP, clock=clock)
    pacer.start()
    return pacer, clock.now


def tick_at(pacer, clock, t0, k):
    """A tick when step k is due (plus the tick's own delay): the steps taken."""
    clock.now = t0 + k * PERIOD + TICK_DELAY
    return pacer.due()


def test_on_time_one_step_per_tick(clock):
    pacer, t0 = started(clock)
    assert [tick_at(pacer, clock, t0, k) for k in range(1, 101)] == [1] * 100
    assert pacer.step == 100 and pacer.slipped_steps == 0
    assert pacer.sim_lag_ms == pytest.approx(TICK_DELAY * 1e3)
    assert pacer.max_sim_lag_ms == pytest.approx(TICK_DELAY * 1e3)


def test_no_step_before_it_is_due(clock):
    pacer, t0 = started(clock)
    clock.now = t0 + 0.9 * PERIOD
    assert pacer.due() == 0
    assert tick_at(pacer, clock, t0, 1) == 1
    assert pacer.due() == 0                 # a second tick in the same period
    assert pacer.step == 1


def test_a_tick_exactly_on_time_takes_its_step(clock):
    pacer, t0 = started(clock)
    for k in range(1, 1001):
        clock.now = t0 + k * PERIOD         # float rounding either way of the due time
        assert pacer.due() == 1


def test_a_stall_of_3_periods_is_caught_up(clock):
    pacer, t0 = started(clock)
    for k in range(1, 11):
        assert tick_at(pacer, clock, t0, k) == 1
    # ticks 11, 12, 13 are missed (the timer skips them): 14 takes steps 11..14 back to back
    assert tick_at(pacer, clock, t0, 14) == 4
    assert pacer.step == 14 and pacer.slipped_steps == 0
    assert pacer.sim_lag_ms == pytest.approx(TICK_DELAY * 1e3)     # caught up
    assert tick_at(pacer, clock, t0, 15) == 1


def test_the_worst_lag_is_kept(clock):
    pacer, t0 = started(clock)
    assert tick_at(pacer, clock, t0, 1) == 1
    clock.now = t0 + 4.5 * PERIOD           # a late tick: steps 2..4
    assert pacer.due() == 3
    assert pacer.sim_lag_ms == pytest.approx(0.5 * PERIOD * 1e3)
    assert tick_at(pacer, clock, t0, 5) == 1
    assert pacer.sim_lag_ms == pytest.approx(TICK_DELAY * 1e3)
    assert pacer.max_sim_lag_ms == pytest.approx(0.5 * PERIOD * 1e3)


def test_a_stall_of_50_periods_catches_up_10_and_slips_40(clock):
    pacer, t0 = started(clock)
    for k in range(1, 11):
        assert tick_at(pacer, clock, t0, k) == 1
    assert tick_at(pacer, clock, t0, 60) == MAX_CATCH_UP      # 50 due: 10 taken
    assert pacer.step == 20 and pacer.slipped_steps == 40
    # against step 0's wall time: sim time is late by the slipped steps
    assert pacer.sim_lag_ms == pytest.approx((40 * PERIOD + TICK_DELAY) * 1e3)
    assert pacer.max_sim_lag_ms == pytest.approx(pacer.sim_lag_ms)
    # the schedule moved by them: on time again, one step per tick, the lag stays
    for k in range(61, 71):
        assert tick_at(pacer, clock, t0, k) == 1
    assert pacer.step == 30 and pacer.slipped_steps == 40
    assert pacer.sim_lag_ms == pytest.approx((40 * PERIOD + TICK_DELAY) * 1e3)


def test_slips_accumulate(clock):
    pacer, t0 = started(clock)
    assert tick_at(pacer, clock, t0, 20) == MAX_CATCH_UP      # 20 due: 10 slipped
    assert tick_at(pacer, clock, t0, 50) == MAX_CATCH_UP      # 30 due (20 + 10 slipped before)
    assert pacer.slipped_steps == 30 and pacer.step == 20
    assert pacer.sim_lag_ms == pytest.approx((30 * PERIOD + TICK_DELAY) * 1e3)


def test_the_bound(clock):
    """However the ticks come, sim time is never more than max_catch_up_steps (plus the
    tick's fraction of a period) behind wall time, once the slipped steps are counted."""
    pacer, t0 = started(clock)
    k = 0
    for gap in [1, 1, 3, 12, 1, 50, 2, 11, 10, 1, 200, 1]:
        k += gap
        tick_at(pacer, clock, t0, k)
        behind_s = (clock.now - t0) - (pacer.step + pacer.slipped_steps) * PERIOD
        assert 0 <= behind_s < PERIOD
    assert pacer.step + pacer.slipped_steps == k


def test_max_catch_up_must_be_positive():
    with pytest.raises(ValueError):
        RealtimePacer(RATE, 0)


# -- the overload warning ---------------------------------------------------------------
def test_no_warning_while_keeping_up():
    monitor = OverloadMonitor(RATE)
    assert monitor.check(0, 0, 0, 0.1) is None
    assert monitor.check(200, 20, 0, 0.3) is None          # 10 %: not more than 10 %
    assert monitor.check(400, 21, 0, 0.3) is None


def test_the_first_second_is_start_up():
    monitor = OverloadMonitor(RATE)
    assert monitor.check(0, 0, 0, 0.1) is None
    assert monitor.check(200, 26, 0, 0.3) is None           # 13 % late, in the first second
    assert monitor.check(400, 27, 0, 0.3) is None           # then keeping up


def test_warning_on_late_commands_then_rate_limited():
    monitor = OverloadMonitor(RATE, startup_s=0.0)
    assert monitor.check(0, 0, 0, 0.1) is None
    detail = monitor.check(200, 37, 14, 120.34)
    assert detail == ('the machine is not keeping up with realtime: 37 of the last 200 '
                      'commands held late, sim time 120.3 ms behind wall, 14 steps slipped so far')
    # still overloaded, but at most one warning every 5 s of sim time (1000 steps)
    assert [monitor.check(k, 37 + 40 * i, 14, 1.0) for i, k in
            enumerate(range(400, 1200, 200), start=1)] == [None] * 4
    assert monitor.check(1200, 250, 14, 2.0) is not None
    assert monitor.check(1400, 290, 14, 2.0) is None


def test_warning_on_slipped_steps_alone():
    monitor = OverloadMonitor(RATE)
    assert monitor.check(200, 0, 0, 0.1) is None
    assert '3 steps slipped so far' in monitor.check(400, 0, 3, 15.2)
    assert monitor.check(600, 0, 3, 15.2) is None           # no new slip, no late command


# -- the command hold limit -------------------------------------------------------------
def test_hold_limit_counts_consecutive_held_steps_from_step_0():
    limit = CommandHoldLimit(3)
    assert [limit.left(True) for _ in range(3)] == [False, False, True]
    assert limit.held == 3


def test_hold_limit_resets_on_a_command():
    limit = CommandHoldLimit(3)
    assert not limit.left(True) and not limit.left(True)
    assert not limit.left(False)
    assert limit.held == 0
    assert [limit.left(True) for _ in range(3)] == [False, False, True]
